"""The shooting's kept states and its Rayleigh–Ritz columns carried by a converging
iteration (jaxgear.steady.periodic_orbit: `record_every`, `tangent_map`), on a small
forced Mathieu chain (16 states: fast)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear import steady as S
from jaxgear.steady import periodic_orbit

N_STEPS, EVERY = 48, 4


def _chain_field(t, y, p):
    """Eight masses in a chain with a periodic stiffness, damping, a weak cubic spring and a
    harmonic force (period 2π/ω)."""
    n = y.shape[0] // 2
    x, v = y[:n], y[n:]
    K = p["K"] * (1.0 + 0.2 * jnp.cos(p["w"] * t))
    f = p["f0"] + p["f"] * jnp.cos(p["w"] * t)
    return jnp.concatenate([v, f - K @ x - p["C"] @ v - p["g"] * x**3])


def _params():
    n = 8
    K = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    K[0, 0] = K[-1, -1] = 1.5
    K = 4.0 * K + 0.5 * np.eye(n)
    return {"K": jnp.asarray(K), "C": jnp.asarray(0.02 * np.eye(n) + 0.005 * K),
            "f0": jnp.linspace(0.2, 0.5, n), "f": jnp.linspace(0.3, 0.1, n), "g": 0.01,
            "w": 1.3}


def _apply(aux, y, W, args, t0, period, n, every=None):
    """A tangent map by forward mode, one jvp per column (the generic product)."""
    def end(z):
        return S._fixed_steps(_chain_field, z, args, t0, period, n)

    JW = jax.vmap(lambda w: jax.jvp(end, (y,), (w,))[1], in_axes=1, out_axes=1)(W)
    if every is None:
        return end(y), JW
    p, ys = S._fixed_steps(_chain_field, y, args, t0, period, n, record=every)
    return p, JW, ys


@pytest.fixture(scope="module")
def orbits():
    p = _params()
    period = 2.0 * np.pi / p["w"]
    kw = {"period": period, "fixed_steps": N_STEPS, "method": "chord", "rtol": 1e-10,
          "atol": 1e-10, "record_every": EVERY}
    solve = jax.jit(lambda p, tm: periodic_orbit(_chain_field, jnp.zeros(16), p, **kw,
                                                 tangent_map=(lambda a: None, _apply)
                                                 if tm else None), static_argnums=1)
    return p, period, solve(p, True), solve(p, False)


def test_kept_states_are_the_period_from_the_solution(orbits):
    p, period, with_tm, plain = orbits
    for o in (with_tm, plain):
        assert bool(o.converged)
        assert o.recorded.shape == (N_STEPS // EVERY, 16)
        ref = S._fixed_steps(_chain_field, o.y0, p, 0.0, period, N_STEPS, every=EVERY)
        np.testing.assert_allclose(o.recorded, ref, rtol=0, atol=1e-13 * float(jnp.max(
            jnp.abs(ref))))
        np.testing.assert_array_equal(o.recorded[0], o.y0)


def test_ritz_columns_ride_along_with_the_converging_iteration(orbits):
    """With a tangent map the check's columns came with the last iteration's period (no
    integration of their own); without one the check ran its own. The same orbit, the same
    multipliers to round-off, and the chord method needed the check (the matrix was formed
    at the start, not at the solution)."""
    _, _, with_tm, plain = orbits
    assert int(with_tm.jacobians) == int(plain.jacobians)
    assert int(with_tm.newton_steps) == int(plain.newton_steps) >= 3  # chord steps
    assert int(with_tm.periods) == int(with_tm.newton_steps)
    assert int(plain.periods) == int(plain.newton_steps) + 1
    np.testing.assert_allclose(with_tm.y0, plain.y0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(with_tm.multipliers, plain.multipliers, rtol=0, atol=1e-9)
    # the multipliers are those of the monodromy matrix at the solution
    J = jax.jacfwd(lambda z: S._fixed_steps(_chain_field, z, _params(), 0.0,
                                            2.0 * np.pi / 1.3, N_STEPS))(with_tm.y0)
    mu = np.linalg.eigvals(np.asarray(J))
    top = np.sort(np.abs(mu))[::-1][:6]
    np.testing.assert_allclose(np.abs(with_tm.multipliers[:6]), top, atol=1e-6)


def test_record_every_must_divide_the_steps():
    with pytest.raises(ValueError, match="record_every=5 must be a divisor of fixed_steps=48"):
        periodic_orbit(_chain_field, jnp.zeros(16), _params(), period=1.0, fixed_steps=48,
                       record_every=5)
    with pytest.raises(ValueError, match="record_every=4 must be a divisor of fixed_steps=None"):
        periodic_orbit(_chain_field, jnp.zeros(16), _params(), period=1.0, record_every=4)


def _free_field(t, y, p):
    """A forced damped oscillator and a free mass (x'' = 0): the free mass's multipliers are
    exactly 1, so J − I is singular and the first chord step is not finite."""
    x, z, v, w = y
    return jnp.stack([v, w, jnp.cos(t) - x - 0.1 * v, 0.0 * z])


@pytest.mark.parametrize("case", ["iteration limit", "step not finite"])
def test_unconverged_orbit_reports_the_last_iterate_evaluated(case):
    """An orbit that stops without converging reports the last iterate whose period was
    integrated: its y0 (finite), residual and kept states belong together (not a step
    beyond it that was never integrated)."""
    if case == "iteration limit":
        f, p, y_guess, period = _chain_field, _params(), jnp.zeros(16), 2.0 * np.pi / 1.3
        kw = {"newton_steps": 2, "tangent_map": (lambda a: None, _apply)}
    else:
        f, p, y_guess, period = _free_field, None, jnp.array([0.1, 0.0, 0.0, 0.2]), 2 * np.pi
        kw = {}
    o = periodic_orbit(f, y_guess, p, period=period, fixed_steps=N_STEPS, method="chord",
                       rtol=1e-15, atol=1e-15, record_every=EVERY, **kw)
    assert not bool(o.converged)
    assert bool(jnp.all(jnp.isfinite(o.y0)))
    P = S._fixed_steps(f, o.y0, p, 0.0, period, N_STEPS)
    assert float(o.residual) > 1e-12  # not converged: a real residual
    np.testing.assert_allclose(float(o.residual), float(jnp.max(jnp.abs(P - o.y0))),
                               rtol=1e-9)
    ref = S._fixed_steps(f, o.y0, p, 0.0, period, N_STEPS, every=EVERY)
    np.testing.assert_allclose(o.recorded, ref, rtol=0, atol=1e-13 * float(jnp.max(
        jnp.abs(ref))))


def _rates(t, y, c):
    """Uncoupled forced first-order decays (multipliers exp(−c_i T)): the periodic solution
    is x_i = (c_i cos t + sin t) / (c_i² + 1)."""
    return jnp.cos(t) - c * y


def test_ride_along_columns_dropped_when_the_prediction_fails():
    """A chord iteration whose contraction was set by a fast mode (the given matrix is zero:
    plain fixed-point steps) predicts convergence too early: that pass carries the Ritz
    columns, does not converge, the columns are dropped, and the check at the solution
    integrates its own. The orbit and the multipliers are still right."""
    mu = np.concatenate([[0.01], np.linspace(0.9, 0.2, 15)])  # multipliers over 2π
    c = jnp.asarray(-np.log(mu) / (2.0 * np.pi))
    period, n = 2.0 * np.pi, 48
    calls = []

    def apply(aux, y, W, args, t0, per, steps, every=None):
        jax.debug.callback(lambda k: calls.append(int(k)), W.shape[1])

        def end(z):
            return S._fixed_steps(_rates, z, args, t0, per, steps)

        JW = jax.vmap(lambda w: jax.jvp(end, (y,), (w,))[1], in_axes=1, out_axes=1)(W)
        if every is None:
            return end(y), JW
        return end(y), JW, S._fixed_steps(_rates, y, args, t0, per, steps, record=every)[1]

    exact = c / (c**2 + 1.0)
    err = jnp.asarray(np.r_[1.0, np.full(15, 1e-7)])
    o = periodic_orbit(_rates, exact + err, c, period=period, fixed_steps=n, method="chord",
                       rtol=0.0, atol=1e-9, monodromy_guess=jnp.zeros((16, 16)),
                       tangent_map=(lambda a: None, apply))
    jax.effects_barrier()
    assert bool(o.converged)
    np.testing.assert_allclose(o.y0, exact, rtol=0, atol=1e-7)  # the 48-step map's orbit
    J = jax.jacfwd(lambda z: S._fixed_steps(_rates, z, c, 0.0, period, n))(o.y0)
    np.testing.assert_allclose(np.sort(np.abs(o.multipliers)),
                               np.sort(np.abs(np.linalg.eigvals(np.asarray(J)))), atol=1e-12)
    # the passes with tangent columns, in order: the ride-along (14 columns, dropped), the
    # matrix formed once the contraction slowed (16: once, not again at the next pass), the
    # check's own columns at the solution (14)
    assert calls == [14, 16, 14], calls
    assert int(o.jacobians) == 1
    assert int(o.periods) == int(o.newton_steps) + 1  # the check integrated its own period
