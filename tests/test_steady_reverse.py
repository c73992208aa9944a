"""Reverse-mode derivatives of periodic steady states by the implicit function theorem
(docs/steady-state.md#derivatives): `jax.grad` through the fixed-step shooting against central
finite differences of converged solves and against the forward-mode derivative."""

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

import jaxgear as jg
from jaxgear.steady import BacklashOscillator, _fixed_steps, periodic_orbit

OSC = {"zeta": 0.05, "b": 1.0, "eps": 0.01, "f_mean": 0.1, "f_amp": 0.02}
N = 256  # fixed steps per forcing period (the oscillator's period is 2π/Ω ≈ 9 time units)


def _field(t, y, o):
    return o.vector_field(t, y)


def _metric(p, which):
    """Mean of x² over one period of the steady state, as a function of `which` = p."""
    osc = BacklashOscillator(**OSC, omega=0.7)
    o = eqx.tree_at(lambda m: getattr(m, which), osc, p)
    orbit = periodic_orbit(_field, jnp.array([1.1, 0.0]), o, period=o.period, rtol=1e-12,
                           atol=1e-12, fixed_steps=N)
    xs = _fixed_steps(_field, orbit.y0, o, 0.0, o.period, N, every=4)[:, 0]
    return jnp.mean(xs**2), orbit.converged


@pytest.mark.slow  # 35-37 s each on the shared 2-core CPU (compilation of three programs)
@pytest.mark.parametrize("which", ["f_amp", "zeta"])
def test_reverse_mode_gradient_matches_finite_differences(which):
    p0 = jnp.asarray(OSC[which])
    f = jax.jit(lambda p: _metric(p, which))
    _, ok = f(p0)
    assert bool(ok)
    g = jax.jit(jax.grad(lambda p: _metric(p, which)[0]))(p0)
    h = 1e-6
    fd = (f(p0 + h)[0] - f(p0 - h)[0]) / (2 * h)
    assert float(g) == pytest.approx(float(fd), rel=1e-5)
    assert abs(float(g)) > 1e-4  # not trivially zero (d/dζ ≈ -0.01, d/dF_a ≈ 1.5 here)
    # the forward-mode derivative of the same solve agrees to round-off
    _, dval = jax.jvp(lambda p: _metric(p, which)[0], (p0,), (jnp.ones(()),))
    assert float(dval) == pytest.approx(float(g), rel=1e-9)


@pytest.mark.slow  # 189 s + 28 s fixture on the shared 2-core CPU (mostly compilation)
def test_gearbox_reverse_gradient_matches_finite_differences(agb_coarse):
    """d(DTE RMS)/d(power) of the coarse AGB's steady state by `jax.grad` (reverse mode
    through the fixed-step shooting, the static equilibrium and the sampling) against central
    differences of converged steady states."""
    from jaxgear.steady import without_runouts

    _, model = agb_coarse
    m = without_runouts(model)
    ss = jg.steady_state(m, jg.LevelFlight())

    def dte_rms(P):
        mi = eqx.tree_at(lambda x: x.power, m, P)
        s = jg.steady_state(mi, jg.LevelFlight(), initial_guess=ss.orbit.y0, throw=False,
                            rtol=1e-11, atol=1e-11)
        return s.metrics["dte_rms"]

    P0 = m.power
    f = jax.jit(dte_rms)
    g = jax.jit(jax.grad(dte_rms))(P0)
    h = 1e-3 * float(P0)
    fd = (f(P0 + h) - f(P0 - h)) / (2 * h)
    assert float(g) == pytest.approx(float(fd), rel=1e-4)
    assert float(g) > 0  # more power, more deflection
