"""The single-DOF gear pair with backlash: shooting continuation against a time-integration
sweep of the same equation (jump frequencies, peak amplitude, coexisting branches), and an
FD check of a steady-state derivative (docs/steady-state.md#the-single-dof-gear-pair)."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear.steady import BacklashOscillator, oscillator_sweep, periodic_orbit

# light load: mean force 0.1 (in units of the backlash times the mesh stiffness), a forcing
# amplitude that makes the teeth separate near resonance (softening, a hysteresis band)
OSC = {"zeta": 0.05, "b": 1.0, "eps": 0.01, "f_mean": 0.1, "f_amp": 0.02}
OMEGAS = np.round(np.arange(0.60, 1.2001, 0.02), 6)


def _field(t, y, o):
    return o.vector_field(t, y)


@eqx.filter_jit
def _ti_point(o, y, n_settle):
    """Integrate n_settle periods from y, then sample one period: (state, samples of x)."""
    T = o.period
    ts = n_settle * T + T * jnp.arange(128.0) / 128
    sol = dfx.diffeqsolve(dfx.ODETerm(_field), dfx.Tsit5(), 0.0, ts[-1] + T / 256, T / 64, y, args=o,
                          saveat=dfx.SaveAt(ts=ts),
                          stepsize_controller=dfx.PIDController(rtol=1e-10, atol=1e-10,
                                                                dtmax=T / 32),
                          max_steps=200_000)
    return sol.ys[0], sol.ys[:, 0]


def _ti_sweep(omegas, n_settle=150):
    """The physical sweep: each frequency starts from the state the previous one ended in."""
    osc = BacklashOscillator(**OSC)
    y = jnp.array([OSC["f_mean"] + OSC["b"], 0.0])
    amp = []
    for w in omegas:
        o = eqx.tree_at(lambda m: m.omega, osc, jnp.asarray(float(w)))
        y, x = _ti_point(o, y, n_settle)
        amp.append(0.5 * float(jnp.max(x) - jnp.min(x)))
    return np.asarray(amp)


def _jump(amp):
    """Index of the largest change between neighbouring frequencies, and its size."""
    d = np.abs(np.diff(amp))
    i = int(np.argmax(d))
    return i, d[i]


@pytest.fixture(scope="module")
def sweeps():
    osc = BacklashOscillator(**OSC)
    up = oscillator_sweep(osc, OMEGAS)
    down = oscillator_sweep(osc, OMEGAS[::-1])
    return up, down


@pytest.mark.slow
def test_jumps_and_peak_match_a_time_integration_sweep(sweeps):
    up, down = sweeps
    assert up["converged"].all() and down["converged"].all()
    ti_up = _ti_sweep(OMEGAS)
    ti_down = _ti_sweep(OMEGAS[::-1])
    for sh, ti in ((up, ti_up), (down, ti_down)):
        i_s, d_s = _jump(sh["amplitude"])
        i_t, _ = _jump(ti)
        assert d_s > 0.3 * np.nanmax(sh["amplitude"])  # a real jump, not a slope
        # the jump happens between the same two frequencies (one grid step resolution)
        assert abs(i_s - i_t) <= 1, (sh["omega"][i_s], sh["omega"][i_t])
        # where the time integration has settled, the two are the same periodic orbit
        far = np.abs(np.arange(OMEGAS.size) - i_s) > 2
        np.testing.assert_allclose(sh["amplitude"][far], ti[far], rtol=1e-3)
    # peak amplitude (on the upper branch, reached sweeping down)
    assert np.max(down["amplitude"]) == pytest.approx(np.max(ti_down), rel=1e-3)


@pytest.mark.slow
def test_two_stable_branches_coexist_in_the_hysteresis_band(sweeps):
    """Softening by contact loss: sweeping up the response jumps up onto the large branch,
    sweeping down it stays on it and jumps down at a lower frequency; in between both
    branches are stable."""
    up, down = sweeps
    a_up = up["amplitude"]
    a_dn = down["amplitude"][::-1]  # back on OMEGAS' order
    i_up, _ = _jump(a_up)  # the up sweep jumps between OMEGAS[i_up] and OMEGAS[i_up + 1]
    i_dn, _ = _jump(a_dn)
    assert a_up[i_up + 1] > 1.5 * a_up[i_up]  # sweeping up: a jump up
    assert a_dn[i_dn] < a_dn[i_dn + 1] / 1.5  # sweeping down: a jump down
    assert OMEGAS[i_dn] < OMEGAS[i_up]
    band = slice(i_dn + 1, i_up + 1)
    assert band.stop - band.start >= 3
    # in the band the down sweep is on the large (contact-loss) branch, the up sweep on the
    # small one, both stable (Floquet multipliers inside the unit circle)
    assert np.all(a_dn[band] > 2.0 * a_up[band])
    assert up["stable"][band].all() and down["stable"][::-1][band].all()
    # the large branch loses contact (x goes below the flank, x < b), the small one does not
    x_min_dn = down["x_max"][::-1] - 2 * a_dn
    x_min_up = up["x_max"] - 2 * a_up
    assert np.all(x_min_dn[band] < OSC["b"]) and np.all(x_min_up[band] > OSC["b"])
    # outside the band the two directions agree (one branch)
    out = np.r_[0:i_dn - 1, i_up + 3:OMEGAS.size]
    np.testing.assert_allclose(a_up[out], a_dn[out], rtol=1e-6)
    # the softening resonance peaks below the linear one (Ω = 1 in these units)
    assert OMEGAS[int(np.argmax(a_dn))] < 1.0


@pytest.mark.slow
def test_steady_state_derivative_matches_finite_differences():
    """d(mean of x²)/d(f_amp) by the implicit function theorem (forward mode) against central
    differences of converged solves."""
    osc = BacklashOscillator(**OSC, omega=0.7)

    def metric(f_amp):
        o = eqx.tree_at(lambda m: m.f_amp, osc, f_amp)
        orbit = periodic_orbit(_field, jnp.array([1.1, 0.0]), o, period=o.period, rtol=1e-11,
                               atol=1e-11, ode_rtol=1e-11, ode_atol=1e-11)
        ts = o.period * jnp.arange(64.0) / 64
        sol = dfx.diffeqsolve(dfx.ODETerm(_field), dfx.Tsit5(), 0.0, ts[-1], o.period / 64,
                              orbit.y0, args=o, saveat=dfx.SaveAt(ts=ts),
                              stepsize_controller=dfx.PIDController(rtol=1e-11, atol=1e-11),
                              adjoint=dfx.ForwardMode())
        return jnp.mean(sol.ys[:, 0] ** 2), orbit.converged

    f = jax.jit(metric)
    a0 = jnp.asarray(OSC["f_amp"])
    (_, ok), (dval, _) = jax.jvp(f, (a0,), (jnp.ones(()),))
    assert bool(ok)
    h = 1e-5
    fd = (f(a0 + h)[0] - f(a0 - h)[0]) / (2 * h)
    assert float(dval) == pytest.approx(float(fd), rel=1e-5)
    assert abs(float(dval)) > 1e-3  # not a trivially zero derivative
