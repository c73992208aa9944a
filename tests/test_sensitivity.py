"""Sensitivities (jaxgear/sensitivity.py): AD against central finite differences, modes, names.

The FD checks use a constant solver step (`diffrax.ConstantStepSize`, dt = 0.02 / f_m set by
`simulate`) so that the discrete map p -> metric is smooth and its derivative is what AD
computes exactly; the central difference with a relative step h = 1e-3 then has truncation
error O(h²) ~ 1e-7 relative; h = 1e-4 was measured too small for the weakly coupled dampings
(elasticities ~ 3e-5, where the solver's ~1e-12 relative rounding noise / h reached 1e-3). The adaptive (default) controller is checked separately at its own tolerance.
"""


import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear import sensitivity as sens

# one parameter of every `wrt` family of the issue
WRT = (
    "bearing1.k_radial",
    "bearing3.k_axial",
    "bearing2.k_tilt",
    "bearing4.c_radial",
    "bearing1.c_axial",
    "bearing3.c_tilt",
    "driving.disk_mass",
    "driven.disk_Id",
    "driven.disk_Ip",
    "driving.density_scale",
    "overload",
    "mesh.damping_ratio",
    "mesh.te_amplitude",
)
METRICS = (
    "bearing1_radial_mean",
    "bearing3_z_mean",
    "bearing2_radial_p2p",
    "dte_std",
    "center_distance_offset_rms",
    "contact_stress_mean",
)
H_REL = 1e-3
SETTINGS = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0,
                "stepsize_controller": dfx.ConstantStepSize()}


@pytest.fixture(scope="module", autouse=True)
def _allow_rank_promotion():
    # jaxgear/solve.py `_postprocess` adds q_s (n,) to (T, n) (reported to the lead); until it
    # broadcasts explicitly, these tests run with implicit rank promotion allowed
    with jax.numpy_rank_promotion("allow"):
        yield


@pytest.fixture(scope="module")
def model(agb_coarse):
    return agb_coarse[1]  # 40 mm casing, built once per session (conftest.py)


@pytest.fixture(scope="module")
def maneuver():
    return jg.LevelFlight(5 * jg.G0)


@pytest.fixture(scope="module")
def reverse(model, maneuver):
    return jg.sensitivities(model, maneuver, metrics=METRICS, wrt=WRT, mode="reverse", **SETTINGS)


def _fd(model, maneuver, wrt, metrics, settings, h_rel=H_REL):
    """Central differences of all metrics for every parameter, in one vmapped program."""
    p0 = sens.get_parameters(model, maneuver, wrt)
    f = sens.metric_function(model, maneuver, metrics, wrt, **settings)
    P = len(wrt)
    base = jnp.stack([p0[n] for n in wrt])
    h = h_rel * jnp.abs(base)
    steps = jnp.concatenate([jnp.diag(h), -jnp.diag(h)], axis=0)  # (2P, P)
    pts = base[None, :] + steps
    vals = eqx.filter_jit(jax.vmap(lambda x: f(dict(zip(wrt, x)))))(pts)  # (2P, M)
    J = (vals[:P] - vals[P:]) / (2.0 * h[None, :]).T
    return np.asarray(J.T), np.asarray(base)  # (M, P)


@pytest.mark.slow  # the 13-parameter reverse-mode Jacobian (minutes)
def test_gradients_match_central_differences(model, maneuver, reverse):
    J_fd, base = _fd(model, maneuver, WRT, METRICS, SETTINGS)
    f0 = np.asarray(reverse.values)
    E_ad = np.asarray(reverse.elasticities())
    E_fd = base[None, :] * J_fd / f0[:, None]
    assert np.all(np.abs(f0) > 0)
    for j, name in enumerate(WRT):
        scale = np.max(np.abs(E_fd[:, j]))
        assert scale > 1e-8, f"{name}: no metric depends on it (scale {scale})"
        err = np.max(np.abs(E_ad[:, j] - E_fd[:, j])) / scale
        assert err < 1e-3, (f"{name}: relative error {err:.2e} of AD vs central FD; "
                            f"AD {E_ad[:, j]}, FD {E_fd[:, j]}")


@pytest.mark.slow  # the 13-parameter reverse-mode Jacobian (minutes)
def test_forward_mode_matches_reverse(model, maneuver, reverse):
    fwd = jg.sensitivities(model, maneuver, metrics=METRICS, wrt=WRT, mode="forward", **SETTINGS)
    J_r, J_f = np.asarray(reverse.jacobian), np.asarray(fwd.jacobian)
    scale = np.max(np.abs(J_r), axis=1, keepdims=True)
    assert np.max(np.abs(J_f - J_r) / scale) < 1e-8
    np.testing.assert_allclose(np.asarray(fwd.values), np.asarray(reverse.values), rtol=1e-12)


@pytest.mark.slow  # rtol 1e-8 forward mode + FD (minutes)
def test_adaptive_controller_gradient(model, maneuver):
    """Adaptive PID controller: AD and FD (h = 1e-3 p) agree to 1e-3 at rtol = 1e-8."""
    wrt = ("bearing1.k_radial", "overload")
    metrics = ("bearing1_radial_mean", "dte_std")
    st = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0,
              "stepsize_controller": dfx.PIDController(rtol=1e-8, atol=1e-10, dtmax=0.25 / 575.0)}
    s = jg.sensitivities(model, maneuver, metrics=metrics, wrt=wrt, mode="forward", **st)
    J_fd, base = _fd(model, maneuver, wrt, metrics, st, h_rel=1e-3)
    E_ad = np.asarray(s.elasticities())
    E_fd = base[None, :] * J_fd / np.asarray(s.values)[:, None]
    for j, name in enumerate(wrt):
        err = np.max(np.abs(E_ad[:, j] - E_fd[:, j])) / np.max(np.abs(E_fd[:, j]))
        assert err < 1e-3, f"{name}: relative error {err:.2e} with the adaptive controller"


@pytest.mark.slow  # the 13-parameter reverse-mode Jacobian (minutes)
def test_labelled_results(reverse):
    d = reverse.as_dict()
    assert set(d) == set(METRICS) and set(d["dte_std"]) == set(WRT)
    i, j = METRICS.index("dte_std"), WRT.index("overload")
    assert float(reverse["dte_std"]["overload"]) == float(reverse.jacobian[i, j])
    E = reverse.as_dict(elasticity=True)["dte_std"]["overload"]
    p, f = float(reverse.parameter_values[j]), float(reverse.values[i])
    np.testing.assert_allclose(float(E), p / f * float(reverse.jacobian[i, j]), rtol=1e-14)
    table = reverse.table()
    assert table.count("\n") == len(METRICS) + 1 and "bearing1.k_radial" in table
    ds = reverse.to_xarray()
    assert ds["jacobian"].shape == (len(METRICS), len(WRT))


def test_parameter_mapping(model, maneuver):
    case = jg.cases.agb_linear()
    p = sens.get_parameters(model, maneuver, ("mesh.damping_ratio", "bearing2.k_radial",
                                               "bearing2.k_tilt", "overload"))
    # ζ recovered from c_m = 2 ζ sqrt(k̄ m_e) with the build's inertias (docs/gear-mesh.md#time-varying-mesh-stiffness)
    np.testing.assert_allclose(float(p["mesh.damping_ratio"]), case.gear_pair.damping_ratio,
                               rtol=1e-10)
    np.testing.assert_allclose(float(p["bearing2.k_radial"]), case.bearings[1].k_radial)
    np.testing.assert_allclose(float(p["overload"]), 5 * jg.G0)
    m2, man2 = sens.set_parameters(model, maneuver, {"bearing2.k_radial": 7e8,
                                                     "bearing2.k_tilt": 3e4, "overload": 1.0,
                                                     "mesh.te_amplitude": 6e-6})
    np.testing.assert_allclose(np.asarray(m2.bearings[1].k),
                               [7e8, 7e8, case.bearings[1].k_axial, 3e4, 3e4,
                                case.bearings[1].k_torsion])
    assert float(man2.accel) == 1.0
    # TE harmonics scaled together with A1 (ratio kept), A1 -> 6 µm
    a = np.asarray(model.mesh.mesh.error.amplitudes)
    np.testing.assert_allclose(np.asarray(m2.mesh.mesh.error.amplitudes), a * 6e-6 / a[0],
                               rtol=1e-14)
    names = sens.parameter_names(model, maneuver)
    assert set(WRT) <= set(names)
    assert len(names) == len(set(names))


@pytest.mark.parametrize(
    ("wrt", "match"),
    [
        ("bearing5.k_radial", "bearing number 5"),
        ("bearing1.c_torsion", "no torsional damping"),
        ("bearing1.k_sideways", "unknown sensitivity parameter"),
        ("driving.disk_mass[3]", "disk index 3"),
        ("mesh.te_amplitude7", "harmonic 7"),
    ],
)
def test_bad_parameter_names(model, maneuver, wrt, match):
    with pytest.raises(ValueError, match=match):
        sens.get_parameters(model, maneuver, (wrt,))


def test_bad_arguments(model, maneuver):
    with pytest.raises(ValueError, match="needs a LevelFlight"):
        sens.get_parameters(model, jg.RotatingBase(radius=7.8, speed_rpm=47.9), ("overload",))
    with pytest.raises(ValueError, match="unknown metric 'dte_max'"):
        jg.sensitivities(model, maneuver, metrics=["dte_max"], wrt=["overload"])
    with pytest.raises(ValueError, match="names a parameter twice"):
        jg.sensitivities(model, maneuver, metrics=["dte_std"], wrt=["overload", "overload"])
    with pytest.raises(ValueError, match="mode='sideways'"):
        jg.sensitivities(model, maneuver, metrics=["dte_std"], wrt=["overload"], mode="sideways")


@pytest.fixture(scope="module")
def rig(rig_coarse):
    return rig_coarse[1]  # 40 mm casing, built once per session (conftest.py)


@pytest.mark.slow  # a 40-case forward-mode sweep through contact loss (~25 s on a quiet machine)
def test_gradient_smooth_across_contact_loss(rig):
    """Sweep the input torque of the lightly loaded rig finely through contact loss.

    Runout off, TE A1 = 8 µm: the TE drives a large mesh-force fluctuation. As the input
    torque falls from 0.17 to 0.11 N·m the minimum mesh force drops from 10 % of the static
    force to zero: the teeth start to separate once per mesh cycle (measured onset near
    0.12 N·m). Far below the onset the teeth rattle and dte_std over a one-period window
    varies on a finer scale in T than any practical sweep, so the sweep spans the onset. The gradient d(dte_std)/dT
    (forward mode) must be a smooth curve: no spikes (second differences small against first
    differences, which a one-sample spike would make ≈ 2× larger) and consistent with the
    finite differences of the values.

    A fixed step is used: with the adaptive controller the accepted step sequence changes
    discretely with T, and the derivative of the *discretised* solution then jumps where it
    does (measured: second differences 1.4× the first ones once the teeth rattle) — a property
    of differentiating through adaptive stepping, not of the smoothed contact model.
    """
    z = jnp.zeros(())
    e, b = (lambda m: m.mesh.mesh.error), (lambda m: m.mesh.mesh.backlash)
    rig = eqx.tree_at(lambda m: (e(m).runout1, e(m).runout2, b(m).runout1, b(m).runout2),
                      rig, (z, z, z, z))
    man = jg.LevelFlight(0.0)
    rig, _ = sens.set_parameters(rig, man, {"mesh.te_amplitude": 8e-6})
    st = {"duration": 1 / 425.0, "transient": 0.004, "sample_rate": 20480.0,
          "adjoint": dfx.ForwardMode(), "stepsize_controller": dfx.ConstantStepSize(),
          "dt0": 1e-5}
    rb1 = float(rig.mesh.mesh.geometry.rb1)

    def one(T):
        def g(T):
            m, _ = sens.set_parameters(rig, man, {"input_torque": T})
            res = jg.simulate(m, man, **st)
            return jg.summarize(res)["dte_std"], jnp.min(res.mesh["force_normal"])

        (f, fmin), (df, _) = jax.jvp(g, (T,), (jnp.ones_like(T),))
        return f, fmin, df

    T = jnp.linspace(0.17, 0.11, 40)
    f, fmin, g = (np.asarray(x) for x in eqx.filter_jit(jax.vmap(one))(T))
    F0 = float(T[0]) / rb1
    assert fmin[0] > 0.05 * F0 and fmin[-1] < 0.01 * F0, (fmin[0], fmin[-1], F0)
    d1, d2 = np.diff(g), np.diff(g, 2)
    assert np.max(np.abs(d2)) < 0.5 * np.max(np.abs(d1)), (np.abs(d2).max(), np.abs(d1).max())
    h = float(T[1] - T[0])
    g_mid = 0.5 * (g[1:] + g[:-1])
    fd = np.diff(f) / h
    assert np.max(np.abs(fd - g_mid)) < 0.05 * np.max(np.abs(g)), np.max(np.abs(fd - g_mid))
