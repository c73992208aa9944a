"""End-to-end runs of the reference-study scripts (experiments/) with tiny settings.

Each study's `main` runs its whole code path (build, one vmapped sweep, summary.csv,
results.nc, figures) on the coarse casing mesh (40 mm) over a few mesh periods, and the
results are checked for physics that does not depend on the settings:

- the bearing force balance: the mesh force is internal to the two gear shafts, so the four
  bearings carry the shafts' d'Alembert load, Σ F_b,x = −(m1 + m2) a_e in the sign
  convention of `jaxgear/bearing.py` (F_b is the load of the shaft on the bearing);
- the monotonic response of the mean centre-distance offset to the overload along x;
- mesh-frequency lines where they belong (k_m and the DTE at f_m; the rig accelerometer's
  largest lines at harmonics of f_m = 425 Hz);
- the mean normal mesh force of the rig equals the transmitted torque over the base radius;
- the built-in case TOML files load back equal to the factories' cases.
"""

import csv
import importlib.util
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

import jaxgear as jg
from jaxgear.metrics import amplitude_spectrum

ROOT = pathlib.Path(__file__).resolve().parents[1]
CASES = ROOT / "jaxgear" / "cases"
M1, M2 = 5.6, 28.7  # gear-shaft masses of the reference study, kg (docs/reference-cases.md#a-accessory-gearbox-stage)
OVERLOADS = (-50.0, 0.0, 50.0)


def _load(name):
    spec = importlib.util.spec_from_file_location(f"_exp_{name}", ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def overload(tmp_path_factory):
    mod = _load("overload_sweep")
    out = tmp_path_factory.mktemp("overload_sweep")
    r = mod.main(duration=0.01, transient=0.005, out=out, overloads_g=OVERLOADS,
                 casing_mesh_size=0.04, verbose=False)
    return mod, r, out


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    mod = _load("centrifuge_validation")
    out = tmp_path_factory.mktemp("centrifuge")
    r = mod.main(duration=0.02, transient=0.01, out=out, casing_mesh_size=0.04,
                 verbose=False)
    return mod, r, out


@pytest.mark.parametrize("name", ["agb", "centrifuge_rig"])
def test_builtin_case_files_load_equal(name):
    assert jg.load_case(CASES / f"{name}.toml") == jg.cases.get(name)


def test_overload_outputs_written(overload):
    _, r, out = overload
    names = ["summary.csv", "results.nc", "extras.csv", "table.md"] + [
        f"{n}.png" for n in ("displacement", "center_distance", "mesh_stiffness",
                             "transmission_error", "backlash", "bearing_loads", "mesh_force",
                             "contact_stress", "casing_acceleration")]
    for n in names:
        assert (out / n).is_file() and (out / n).stat().st_size > 0, n
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["overload_g", *jg.SUMMARY_NAMES]
    assert rows[1][0] == "g"  # the units row
    assert [float(x[0]) for x in rows[2:]] == list(OVERLOADS)
    with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
        assert ds.sizes["overload_g"] == len(OVERLOADS)
        np.testing.assert_allclose(ds["bearing1_x_mean"].values,
                                   np.asarray(r["sweep"].summary["bearing1_x_mean"]), rtol=1e-12)
    assert np.all(np.asarray(r["sweep"].responses.result._value) == 0)


def test_overload_mass_from_case_data(overload):
    mod, r, _ = overload
    # the case closes the study's gear-shaft masses with its gear-body disks (docs/reference-cases.md#a-accessory-gearbox-stage)
    assert mod.shaft_mass(r["case"]) == pytest.approx(M1 + M2, rel=1e-12)


def test_bearing_force_balance_static(overload):
    """Static equilibrium: Σ F_b = −(m1 + m2)(a_e, g, 0) exactly (Guyan is exact statically)."""
    _, r, _ = overload
    model = r["model"]
    for a_g in (-50.0, 50.0):
        q = jg.static_equilibrium(model, jg.LevelFlight(a_g * jg.G0))
        F = sum(np.asarray(b.load(q, jnp.zeros_like(q)))[:3] for b in model.bearings)
        np.testing.assert_allclose(F, -(M1 + M2) * np.array([a_g * jg.G0, jg.G0, 0.0]),
                                   rtol=1e-8, atol=1e-6)


def test_bearing_force_balance_dynamic(overload):
    """Time-mean Σ F_b,x over the window vs −(m1 + m2) a_e at every overload.

    The slope in a_e is exact to 1e-5 (the base load enters linearly). With the static mesh
    correction vector in the Ritz basis the internal mesh force no longer leaks into the
    bearing sum; what is left at each overload is the start-up transient averaged over the
    short window: bounded by 1e-4 of the mean normal mesh force (measured 1.4e-5 in x,
    2.4e-5 in y with these tiny settings; 1e-6 and 2e-6 in the default 0.05 s run).
    """
    _, r, _ = overload
    e = r["extras"]
    a = np.asarray(OVERLOADS) * jg.G0
    sx, sy = e["bearing_sum_x"], e["bearing_sum_y"]
    slope = np.polyfit(a, sx, 1)[0]
    assert slope == pytest.approx(-(M1 + M2), rel=1e-5)
    fn = e["mesh_force_normal_mean"]
    assert np.all(np.abs(sx + (M1 + M2) * a) < 1e-4 * fn)
    assert np.all(np.abs(sy + (M1 + M2) * jg.G0) < 1e-4 * fn)
    # the inertia columns written by the script carry the same convention
    np.testing.assert_allclose(e["inertia_x"], -(M1 + M2) * a, rtol=1e-12)


def test_center_distance_offset_monotonic(overload):
    """+a_e loads both shafts towards −x; the heavier driven shaft (at +x) moves more, so the
    mean centre-distance offset falls monotonically, and by a fixed amount per g (linear)."""
    _, r, _ = overload
    da = np.asarray(r["sweep"].summary["center_distance_offset_mean"])
    assert np.all(np.diff(da) < 0)
    step = np.diff(da)
    assert step[0] == pytest.approx(step[1], rel=0.05)


def test_mesh_lines_at_mesh_frequency(overload):
    """The largest k_m line is at f_m; so is the largest DTE line above the once-per-rev band.

    The 10 ms window holds a quarter of a driving-shaft revolution, so the runout terms of the
    DTE (8 / 11 µm at 25 / 10 Hz) are a slow curve across it whose leakage would swamp the f_m
    line: a fitted cubic is removed first (it leaves < 2 % of the runout, far below the f_m
    line, and takes almost nothing from a line with 5.75 periods in the window).
    """
    _, r, _ = overload
    res = r["sweep"].responses
    fs = 1.0 / float(res.ts[0, 1] - res.ts[0, 0])
    f_m = r["model"].f_mesh
    t = np.asarray(res.ts[0] - res.ts[0, 0])
    for name, fmin in (("stiffness", 1.0), ("dte", 0.5 * f_m)):
        x = np.asarray(res.mesh[name])
        trend = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyfit(t, x.T, 3))
        f, amp = amplitude_spectrum(x - trend, fs, axis=1)
        band = f >= fmin
        peak = f[band][np.argmax(amp[:, band], axis=1)]
        np.testing.assert_allclose(peak, f_m, atol=0.5 * (f[1] - f[0]), err_msg=name)


@pytest.mark.slow  # the rig study end to end (~35 s on a quiet machine; the fast tier runs the AGB one)
def test_rig_outputs_and_g_levels(rig):
    _, r, out = rig
    for n in ("summary.csv", "results.nc", "lines.csv", "table.md", "acceleration_time.png",
              "acceleration_spectra.png", "lines_vs_g.png"):
        assert (out / n).is_file() and (out / n).stat().st_size > 0, n
    # 7.8 m at 33.8 / 47.9 / 58.6 r/min gives ≈ 10 / 20 / 30 g (docs/maneuvers.md)
    np.testing.assert_allclose(np.asarray(r["sweep"].overload_g), [0, 10, 20, 30], atol=0.1)
    assert np.all(np.asarray(r["sweep"].responses.result._value) == 0)


@pytest.mark.slow  # the rig study end to end (~35 s on a quiet machine; the fast tier runs the AGB one)
def test_rig_accelerometer_lines_at_mesh_harmonics(rig):
    """The rig accelerometer (casing x acceleration) responds to the mesh: the 5 largest lines
    (local maxima) of its spectrum each lie within one frequency bin of a mesh harmonic
    k·f_m, k ≥ 1, f_m = z1 n1 = 17 × 25 Hz = 425 Hz, in every g case."""
    _, r, _ = rig
    f, a = r["spectrum"]
    f_m = r["model"].f_mesh
    assert f_m == pytest.approx(17 * 1500.0 / 60.0, rel=1e-12)
    df = f[1] - f[0]
    for i in range(a.shape[0]):
        ai = a[i]
        j = np.arange(1, len(ai) - 1)
        j = j[(ai[j] > ai[j - 1]) & (ai[j] > ai[j + 1])]
        top = f[j[np.argsort(ai[j])[::-1][:5]]]
        k = np.maximum(np.round(top / f_m), 1.0)
        assert np.all(np.abs(top - k * f_m) <= df), (i, top)


@pytest.mark.slow  # the rig study end to end (~35 s on a quiet machine; the fast tier runs the AGB one)
def test_rig_mean_mesh_force_equals_torque(rig):
    """Time-mean normal mesh force = T_in / (r_b1 cos β_b) within 1 % in every g case, with
    T_in = P / ω1 and the base radius and base helix angle in closed form from the case's gear
    data (ISO 21771: α_t = atan(tan α_n / cos β), r_b1 = z1 m_n cos α_t / (2 cos β),
    tan β_b = tan β cos α_t). The tooth-contact loss and static-correction leak of the old
    model gave 310 N against 47 N here."""
    _, r, _ = rig
    case = r["case"]
    gp = case.gear_pair
    t_in = case.operating.power / case.operating.speed
    alpha_t = np.arctan(np.tan(gp.pressure_angle_n) / np.cos(gp.helix_angle))
    r_b1 = gp.teeth1 * gp.module_n * np.cos(alpha_t) / (2.0 * np.cos(gp.helix_angle))
    beta_b = np.arctan(np.tan(gp.helix_angle) * np.cos(alpha_t))
    fn = np.asarray(r["sweep"].responses.mesh["force_normal"]).mean(axis=1)
    np.testing.assert_allclose(fn, t_in / (r_b1 * np.cos(beta_b)), rtol=0.01)


@pytest.mark.slow  # the rig study end to end (~35 s on a quiet machine; the fast tier runs the AGB one)
def test_rig_bearing_force_balance(rig):
    """On the arm, Σ F_b,x grows as Ω² (m R + Σ m x): the centrifugal d'Alembert load of the
    shafts (their x-offsets add the centripetal gradient). Checked on the increments from the
    0 g case, which removes the (g-independent) mesh-force leak."""
    _, r, _ = rig
    b = r["balance"]
    dsum = b["sum_x"][1:] - b["sum_x"][0]
    np.testing.assert_allclose(dsum, b["centrifugal_x"][1:], rtol=2e-3)
    # the shaft mass from the case data equals the condensed FE mass (rigid x translation)
    m_fe = 0.0
    for s in r["model"].substructures[:2]:
        ix = np.arange(0, 6 * len(s.node_names), 6)
        m_fe += float(np.asarray(s.M)[np.ix_(ix, ix)].sum())
    assert b["mass"] == pytest.approx(m_fe, rel=1e-9)
