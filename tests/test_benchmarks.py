"""The benchmark harness and its SciPy baseline (benchmarks/).

One run of `python benchmarks/run.py --quick --only a` (AGB case, casing mesh 40 mm, a
window of ~2 ms after 1 ms; jaxgear at default settings, the Dopri8 rtol 1e-10 reference and
the SciPy baseline with its method selection) is shared by the tests of this module:

- the SciPy baseline integrates the same equations: its bearing loads and DTE agree with
  jaxgear's tight-tolerance reference to 1e-3 (total) and its *fluctuating* part (about the
  time mean, which is what the dynamics produce from the shared static equilibrium) to 1e-2;
- the NumPy mesh force equals jaxgear's `GearMesh.force` at random states (to rounding);
- run.py writes the table as CSV and JSON with the documented columns.
"""

import json
import pickle
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import scipy_baseline as sb

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    p = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--only", "a",
         "--methods", "RK45,DOP853", "--out", str(out)],
        capture_output=True, text=True, timeout=900, check=False,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out, p.stdout


def _raw(out, tag):
    d = np.load(out / "raw" / f"{tag}.npz")
    return d["ts"], d["bearing_loads"], d["dte"]


def _rel(x, ref):
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def _fluct(x):
    return x - x.mean(axis=0, keepdims=True)


def test_scipy_baseline_integrates_the_same_equations(quick_run):
    out, _ = quick_run
    ts_r, F_r, d_r = _raw(out, "ref_a")
    ts_s, F_s, d_s = _raw(out, "scipy_a")
    np.testing.assert_array_equal(ts_s, ts_r)
    assert F_s.shape == F_r.shape and F_r.shape[1:] == (4, 6)
    for i in range(4):
        Fr, Fs = F_r[:, i, :3], F_s[:, i, :3]
        assert _rel(Fs, Fr) < 1e-3, f"bearing {i + 1}: total load"
        assert _rel(_fluct(Fs), _fluct(Fr)) < 1e-2, f"bearing {i + 1}: fluctuation"
    assert _rel(d_s, d_r) < 1e-3
    assert _rel(_fluct(d_s), _fluct(d_r)) < 1e-2
    # the window is really dynamic (the comparison of the fluctuation is meaningful)
    assert np.ptp(d_r) > 1e-3 * np.max(np.abs(d_r))


def test_jaxgear_default_against_reference(quick_run):
    out, _ = quick_run
    _, F_j, _d_j = _raw(out, "jax_a")
    _, F_r, _d_r = _raw(out, "ref_a")
    # the accuracy targets at default settings: 1 % bearing loads, 2 % DTE RMS
    rows = json.loads((out / "results.json").read_text())["rows"]
    ja = next(r for r in rows if r["code"] == "jaxgear" and r["bench"] == "a")
    assert ja["bearing_err"] == pytest.approx(
        max(_rel(F_j[:, i, :3], F_r[:, i, :3]) * np.max(np.abs(F_r[:, i, :3]))
            / np.max(np.linalg.norm(F_r[:, i, :3], axis=-1)) for i in range(4)), rel=1e-9)
    assert ja["bearing_err"] < 1e-2
    assert ja["dte_rms_err"] < 2e-2


def test_numpy_mesh_force_matches_jaxgear(quick_run):
    out, _ = quick_run
    with open(out / "models" / "agb.pkl", "rb") as f:
        model = pickle.load(f)
    mesh = model.mesh.mesh
    nm = sb.NumpyMesh.from_jax(mesh)
    rng = np.random.default_rng(1)
    for ramp in (1.0, 0.3):  # the physical element, and during the start-up ramp
        q = rng.normal(size=12) * 2e-5
        q[6:9] += 5e-5 * nm.e_c  # a centre-distance offset of tens of µm
        qd = rng.normal(size=12) * 1e-2
        t = float(rng.uniform(0.0, 0.02))
        Q, Fn, delta = nm.force(t, q, qd, ramp)
        f = mesh.force(t, jnp.asarray(q), jnp.asarray(qd), ramp)
        np.testing.assert_allclose(Fn, float(f.F_n), rtol=1e-10)
        np.testing.assert_allclose(delta, float(f.delta), rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(Q, np.asarray(f.generalized_force), rtol=1e-10,
                                   atol=1e-10 * np.max(np.abs(Q)))


def test_run_writes_table(quick_run):
    out, stdout = quick_run
    assert "SciPy/jax" in stdout and "bearing err" in stdout
    lines = (out / "results.csv").read_text().strip().splitlines()
    assert lines[0].split(",")[:3] == ["bench", "code", "title"]
    data = json.loads((out / "results.json").read_text())
    codes = {(r["bench"], r["code"]) for r in data["rows"]}
    assert codes == {("a", "jaxgear"), ("a", "scipy")}
    for r in data["rows"]:
        assert r["warm_s"] > 0 and r["peak_rss_mb"] > 0 and r["n_dof"] == 102
    sel = data["meta"]["scipy_selection"]["agb"]  # selected per model
    assert sel["chosen"]["method"] in ("RK45", "DOP853")
    assert len(data["rows"]) == len(lines) - 1


def test_constant_maneuvers_only(quick_run):
    out, _ = quick_run
    with open(out / "models" / "agb.pkl", "rb") as f:
        model = pickle.load(f)
    ramp = jg.LevelFlight(10 * jg.G0, profile=lambda t: jnp.minimum(t / 0.01, 1.0))
    with pytest.raises(ValueError, match="time-varying a_eff"):
        sb.export_reduced(model, ramp, q_s=np.zeros(model.n_dof))
