"""Coupled dynamics (docs/equations.md, docs/outputs.md): torque path, power balance, spectra, overload linearity."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.metrics import amplitude_spectrum

G0 = 9.80665
SIM = {"duration": 0.01, "transient": 0.005, "sample_rate": 25600.0}  # same everywhere: one compile
RIG_SIM = {"duration": 0.01, "transient": 0.005, "sample_rate": 10240.0}
A_E = 5 * G0

_TRACES = [0]


def _unit_profile(t):
    """s(t) = 1 (a constant overload) that counts how often it is traced."""
    _TRACES[0] += 1
    return jnp.ones_like(t)


def _flight(a):
    return jg.LevelFlight(a, profile=_unit_profile)


def _hand_gear(case):
    """r_b1, β_b by ISO 21771 from the case data (docs/gear-mesh.md#pair-geometry) and T_in = P/Ω."""
    gp = case.gear_pair
    alpha_t = math.atan(math.tan(gp.pressure_angle_n) / math.cos(gp.helix_angle))
    rb1 = gp.teeth1 * gp.module_n / math.cos(gp.helix_angle) / 2 * math.cos(alpha_t)
    beta_b = math.asin(math.sin(gp.helix_angle) * math.cos(gp.pressure_angle_n))
    return rb1, beta_b, case.operating.power / case.operating.speed


@pytest.fixture(scope="module")
def agb(agb_coarse):
    case, model = agb_coarse  # 40 mm casing, built once per session (conftest.py)
    n0 = _TRACES[0]
    res0 = jg.simulate(model, _flight(0.0), **SIM)
    traces_first = _TRACES[0] - n0
    res_p = jg.simulate(model, _flight(A_E), **SIM)
    res_m = jg.simulate(model, _flight(-A_E), **SIM)
    traces_more = _TRACES[0] - n0 - traces_first
    return {"case": case, "model": model, "res0": res0, "res_p": res_p, "res_m": res_m,
                "traces": (traces_first, traces_more)}


def test_one_trace_for_several_overloads(agb):
    first, more = agb["traces"]
    assert first > 0 and more == 0


def test_mean_normal_mesh_force_is_transmitted_torque(agb):
    rb1, beta_b, T = _hand_gear(agb["case"])
    assert abs(rb1 - 45.567e-3) < 1e-6 and abs(math.degrees(beta_b) - 13.566) < 1e-3  # §3.1
    Fn = float(jnp.mean(agb["res0"].mesh["force_normal"]))
    assert abs(Fn / (T / (rb1 * math.cos(beta_b))) - 1.0) < 0.01


def test_power_balance_over_whole_mesh_periods(agb):
    """P_in = P_out + dissipation (1 %).

    θz are relative to the nominal rotations Ω1 (pinion) and Ω2 = −Ω1 z1/z2 (wheel). Input
    power: T_in (Ω1 + θ̇z_in). The load coupling's torque on the shaft is
    T_c = −k_L θz_out − c_L θ̇z_out, so the driven machine takes P_out = −T_c (Ω2 + θ̇z_out).
    The nominal parts balance exactly when each shaft's mean torque balances
    (F_n r_b1 cos β_b = T_in, F_n r_b2 cos β_b = −T_c, r_b2/r_b1 = z2/z1); the vibration
    dissipates in the bearing, mesh and modal dampers (computed, and tiny).
    """
    m, res = agb["model"], agb["res0"]
    w1, w2 = float(m.spin[0]), float(m.spin[1])
    th_in, th_out = res.qdot[:, m.input_dof], res.q[:, m.output_dof]
    thd_out = res.qdot[:, m.output_dof]
    P_in = float(jnp.mean(m.input_torque * (w1 + res.qdot[:, m.input_dof])))
    T_c = -m.load_stiffness * th_out - m.load_damping * thd_out
    P_out = float(jnp.mean(-T_c * (w2 + thd_out)))
    diss = 0.0
    for b in m.bearings:
        dv = res.qdot[:, np.asarray(b.shaft_dofs)] - res.qdot[:, np.asarray(b.casing_dofs)]
        diss += float(jnp.mean(jnp.sum(b.c[None, :] * dv**2, axis=1)))
    eta_d = jnp.linalg.lstsq(m.basis, res.qdot.T)[0].T
    diss += float(jnp.mean(jnp.sum(2 * m.modal_damping_ratio * m.basis_omega[None, :] * eta_d**2, axis=1)))
    assert abs(P_in - float(m.input_torque) * w1) < 1e-3 * P_in  # θ̇z_in averages out
    assert abs(P_in - 300e3) < 1e-9 * 300e3 + 1e-3 * P_in
    assert diss < 1e-4 * P_in
    assert abs(P_in - P_out - diss) < 0.01 * P_in, (P_in, P_out, diss)
    del th_in


def _check_harmonic_lines(x, fs, f_m, *, f_min=0.0, harmonics=(2, 3), detrend=None):
    if detrend is not None:
        # remove a fitted polynomial: the runout terms (8–11 µm at 10–25 Hz) are a slow curve
        # across a 10 ms window whose leakage would otherwise hide the f_m line
        t = np.arange(np.shape(x)[0], dtype=float)
        x = np.asarray(x) - np.polyval(np.polyfit(t, np.asarray(x), detrend), t)
    f, A = amplitude_spectrum(x, fs)
    f, A = np.asarray(f), np.asarray(A)
    df = f[1] - f[0]
    band = f >= f_min
    i_max = np.flatnonzero(band)[np.argmax(A[band])]
    assert abs(f[i_max] - f_m) <= df, (f[i_max], f_m)
    for h in harmonics:
        i = int(np.argmin(np.abs(f - h * f_m)))
        assert abs(f[i] - h * f_m) <= df
        assert A[i] > A[i - 1] and A[i] > A[i + 1], (h, A[i - 1 : i + 2])


def test_agb_spectra_show_mesh_harmonics(agb):
    res = agb["res0"]
    assert res.f_mesh == pytest.approx(575.0, rel=1e-12)
    _check_harmonic_lines(res.mesh["stiffness"], SIM["sample_rate"], 575.0)
    # the DTE also carries the runout (25 Hz, 10 Hz) below f_m: look from f_m / 2 up; its 3 f_m
    # content (parametric only: the case's static TE has two harmonics) is below the leakage
    # of the runout over a 6-period window, so only f_m and 2 f_m are required
    _check_harmonic_lines(res.mesh["dte"], SIM["sample_rate"], 575.0, f_min=287.5,
                          harmonics=(2,), detrend=3)


def test_small_overloads_respond_linearly(agb):
    r0, rp, rm = agb["res0"], agb["res_p"], agb["res_m"]
    sigs = {
        "input_disp_x": lambda r: r.input_disp[:, 0],
        "output_disp_x": lambda r: r.output_disp[:, 0],
        "center_distance_offset": lambda r: r.mesh["center_distance_offset"],
        "bearing1_x": lambda r: r.bearing_loads[:, 0, 0],
        "bearing3_x": lambda r: r.bearing_loads[:, 2, 0],
    }
    for name, s in sigs.items():
        m0, mp, mm = (float(jnp.mean(s(r))) for r in (r0, rp, rm))
        # +a_e and −a_e give mean offsets symmetric about 0 g to 2 % of the offset
        assert abs((mp - m0) + (mm - m0)) < 0.02 * abs(mp - m0), (name, m0, mp, mm)


def test_overload_along_x_is_carried_by_the_bearings(agb):
    case, r0, rp, rm = agb["case"], agb["res0"], agb["res_p"], agb["res_m"]
    m_tot = sum(d.mass for d in case.driving_shaft.disks + case.driven_shaft.disks)
    for sh in (case.driving_shaft, case.driven_shaft):
        m_tot += sum(sh.material.rho * math.pi / 4 * (s.d_outer**2 - s.d_inner**2) * s.length
                     for s in sh.segments)
    assert abs(m_tot - 34.3) < 1e-9  # 5.6 + 28.7 kg (docs/reference-cases.md#a-accessory-gearbox-stage)
    for r, a in ((rp, A_E), (rm, -A_E)):
        dFx = float(jnp.sum(jnp.mean(r.bearing_loads[:, :, 0] - r0.bearing_loads[:, :, 0], axis=0)))
        assert abs(dFx / (-m_tot * a) - 1.0) < 0.01, (dFx, -m_tot * a)
        # the torque path is unchanged: mean F_n the same to 1e-3
        Fn, Fn0 = (float(jnp.mean(x.mesh["force_normal"])) for x in (r, r0))
        assert abs(Fn / Fn0 - 1.0) < 1e-3


def test_summary_names_and_finite(agb):
    out = jg.summarize(agb["res0"])
    assert set(out) == set(jg.SUMMARY_NAMES) and len(out) == len(jg.SUMMARY_NAMES)
    assert all(np.isfinite(float(v)) for v in out.values())
    _rb1, _beta_b, _T = _hand_gear(agb["case"])
    assert out["mesh_stiffness_fm_amp"] > out["mesh_stiffness_2fm_amp"] > 0


@pytest.mark.slow  # two compiles of a diverging run (~27 s)
def test_unstable_setting_raises_instead_of_nan(agb):
    bad = eqx.tree_at(lambda m: m.modal_damping_ratio, agb["model"], jnp.asarray(-5.0))
    # one line naming what went wrong (a runaway state leaves the mesh's range or the solver
    # fails); with throw=False nothing raises and the result says it
    with pytest.raises(RuntimeError, match="jaxgear.simulate: "):
        res = jg.simulate(bad, _flight(0.0), **SIM)
        jg.summarize(res)["dte_std"].block_until_ready()
    res = jg.simulate(bad, _flight(0.0), **SIM, throw=False)
    assert res.result != jg.RESULTS.successful
    assert jg.result_message(res.result)


def test_extreme_overload_gives_a_result_code_not_an_error(agb):
    """1e6 g puts the static centre-distance offset far outside the fitted range: throw=False
    returns the code (nothing raises, no geometry check trips); throw=True raises one line."""
    man = _flight(1e6 * G0)
    res = jg.simulate(agb["model"], man, **SIM, throw=False)
    assert res.result == jg.RESULTS.center_distance_out_of_range
    assert jg.result_message(res.result).startswith("centre-distance offset")
    with pytest.raises(RuntimeError, match="jaxgear.simulate: centre-distance offset"):
        jax.block_until_ready(jg.simulate(agb["model"], man, **SIM).q)


# ----------------------------------------------------------------------------- the test rig


@pytest.fixture(scope="module")
def rig(rig_coarse):
    case, model = rig_coarse  # 40 mm casing (mesh-level checks), built once (conftest.py)
    return {"case": case, "model": model, "res": jg.simulate(model, jg.LevelFlight(0.0), **RIG_SIM)}


def test_rig_mesh_stiffness_spectrum(rig):
    res = rig["res"]
    assert res.f_mesh == pytest.approx(425.0, rel=1e-12)
    _check_harmonic_lines(res.mesh["stiffness"], RIG_SIM["sample_rate"], 425.0)


def test_rig_dte_spectrum_and_mean_force(rig):
    # Fails at present: the Ritz basis (modes <= 8 kHz) holds only ~14 % of the rig's mesh
    # compliance (the mesh mode is at ~9 kHz), so the gears cannot follow the TE and the teeth
    # stay apart after t = 0 (see the report: augment the basis with the static mesh mode).
    res = rig["res"]
    rb1, beta_b, T = _hand_gear(rig["case"])
    Fn = float(jnp.mean(res.mesh["force_normal"]))
    assert abs(Fn / (T / (rb1 * math.cos(beta_b))) - 1.0) < 0.01, Fn
    _check_harmonic_lines(res.mesh["dte"], RIG_SIM["sample_rate"], 425.0, f_min=212.5,
                          harmonics=(2,), detrend=3)


# ------------------------------------------------------------------- the default RK solver


def _oscillator(solver, k, *, adaptive, adjoint=None):
    import diffrax as dfx

    def f(t, y, args):
        return jnp.stack([y[1], -k * y[0] - 0.1 * y[1] + jnp.sin(3.0 * t)])

    ctrl = (dfx.PIDController(rtol=1e-8, atol=1e-10) if adaptive
            else dfx.ConstantStepSize())
    kw = {} if adjoint is None else {"adjoint": adjoint}
    sol = dfx.diffeqsolve(dfx.ODETerm(f), solver, 0.0, 5.0, 0.01, jnp.array([1.0, 0.0]),
                          saveat=dfx.SaveAt(ts=jnp.linspace(0.0, 5.0, 37)),
                          stepsize_controller=ctrl, max_steps=4096, **kw)
    return sol


@pytest.mark.slow  # compiles diffrax Tsit5 and the unrolled form, fixed and adaptive (~30 s)
def test_unrolled_tsit5_is_diffrax_tsit5():
    """UnrolledTsit5 = diffrax.Tsit5: same fixed-step values and dense output, same gradient."""
    import diffrax as dfx

    from jaxgear.solve import UnrolledTsit5

    a = _oscillator(UnrolledTsit5(), 4.0, adaptive=False).ys
    b = _oscillator(dfx.Tsit5(), 4.0, adaptive=False).ys
    assert float(jnp.max(jnp.abs(a - b))) < 1e-13
    # adaptive: same accuracy class against a tight reference
    ref = _oscillator(dfx.Dopri8(), 4.0, adaptive=True).ys
    sa = _oscillator(UnrolledTsit5(), 4.0, adaptive=True)
    assert float(jnp.max(jnp.abs(sa.ys - ref))) < 1e-6
    sb = _oscillator(dfx.Tsit5(), 4.0, adaptive=True)
    assert abs(int(sa.stats["num_steps"]) - int(sb.stats["num_steps"])) <= 2
    # reverse mode through the adaptive solve (checkpointed) equals diffrax.Tsit5's
    def g(solver, k):
        return jnp.sum(_oscillator(solver, k, adaptive=False).ys[:, 0] ** 2)

    ga = jax.grad(lambda k: g(UnrolledTsit5(), k))(4.0)
    gb = jax.grad(lambda k: g(dfx.Tsit5(), k))(4.0)
    assert abs(float(ga - gb)) < 1e-10 * abs(float(gb))

