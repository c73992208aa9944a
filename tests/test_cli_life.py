"""The life metrics of rolling bearings in the outputs of `jaxgear run` and `jaxgear sweep`
(docs/outputs.md#bearing-life-metrics): `summary.csv` and `results.nc` carry
`bearing{i}_L10h`, `bearing{i}_L10r` and `bearing{i}_contact_stress_max` with their units,
finite and equal to `jaxgear.summarize(response, model)`.

The fast tests check the file layer with a synthetic response and given life values. The
slow tests run the real command in-process on the centrifuge rig with its four 6204 ball
bearings on rigid ground: two with the solve replaced by a stand-in response of that model
(the journals displaced into their bearings, so every bearing is loaded), which check the
wiring from the model to the files, and one with the real solve. (The rolling-bearing model's
build and the eager life metrics take longer than a fast test may.)
"""

import csv
import dataclasses
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr
from _synthetic import response as synthetic_response

import jaxgear as jg
from jaxgear.gearbox import model_bearings
from jaxgear.metrics import LIFE_METRIC_NAMES, life_names_of

LIFE_UNITS = {"L10h": "h", "L10r": "h", "contact_stress_max": "Pa"}


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """`(case file, case, model)`: the rolling-bearing rig on rigid ground, built once."""
    case = dataclasses.replace(jg.cases.centrifuge_rig(), casing=jg.RigidCasing())
    path = tmp_path_factory.mktemp("case") / "rig_rolling_rigid.toml"
    jg.save_case(case, path)
    model = jg.build(case)
    assert all(isinstance(b, jg.RollingBearing) for b in model_bearings(model))
    return path, case, model


@jax.jit
def _loads(bearings, q, qd, ts):
    return jax.vmap(lambda q, qd, t: jnp.stack([b.load(q, qd, t) for b in bearings]))(q, qd, ts)


def _stand_in(model, shift=0.0):
    """A Response of `model`: the synthetic response's mesh and casing signals, and journals
    pressed `(4 + shift) µm` into their bearings along x, with a 1 µm mesh-frequency wobble
    in y; the bearing loads are the model's bearings' forces at that motion; Δa 1 µm."""
    res = synthetic_response(shift)
    ts = np.asarray(res.ts)
    w = 2 * np.pi * 400.0 * (ts - ts[0])
    q = np.zeros((ts.size, model.n_dof))
    for b in model_bearings(model):
        ix, iy = b.shaft_dofs[:2]
        q[:, ix] = float(b.clearance) + (4.0 + shift) * 1e-6 * (1.0 + 0.2 * np.sin(w))
        q[:, iy] = 1e-6 * np.cos(w)
    qd = np.gradient(q, ts, axis=0)
    q, qd = jnp.asarray(q), jnp.asarray(qd)
    loads = _loads(tuple(model_bearings(model)), q, qd, jnp.asarray(ts))
    mesh = {**res.mesh, "center_distance_offset": jnp.full(ts.size, 1e-6)}  # inside the fit
    return eqx.tree_at(lambda r: (r.q, r.qdot, r.q_static, r.bearing_loads, r.mesh), res,
                       (q, qd, jnp.zeros(model.n_dof), loads, mesh))


def _cli(monkeypatch, tmp_path, capsys, model, *args):
    from jaxgear import _build, cli, io

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(io, "enable_compilation_cache", lambda path=None: None)
    monkeypatch.setattr(_build, "build", lambda case: model)  # the module's model, built once
    code = cli.main(list(args))
    cap = capsys.readouterr()
    assert code == 0, cap.err
    return cap.out


def _life_names(n_bearings=4):
    return tuple(f"bearing{i}_{m}" for i in range(1, n_bearings + 1) for m in LIFE_METRIC_NAMES)


def _check_files(out, expected: list[dict], case):
    """summary.csv and results.nc of `out` hold the life metrics of `expected` (one summary
    per case), with units, finite."""
    life = _life_names()
    with open(out / "summary.csv", newline="") as fh:
        header, units, *rows = list(csv.reader(fh))
    assert header == ["overload_g", *jg.SUMMARY_NAMES, *life]
    assert units[-len(life):] == [LIFE_UNITS[n.split("_", 1)[1]] for n in life]
    vals = np.array(rows, dtype=float)
    assert vals.shape == (len(expected), len(header)) and np.all(np.isfinite(vals))
    with xr.open_dataset(out / "results.nc") as ds:
        for n in life:
            j = header.index(n)
            want = np.array([float(e[n]) for e in expected])
            np.testing.assert_allclose(vals[:, j], want, rtol=1e-13, atol=0)
            np.testing.assert_allclose(ds[n].values.reshape(-1), want, rtol=1e-13, atol=0)
            assert ds[n].attrs["units"] == LIFE_UNITS[n.split("_", 1)[1]]
            i = int(n[len("bearing"):n.index("_")])
            assert f"bearing {i} ({case.bearings[i - 1].name})" in ds[n].attrs["long_name"]
        # the other metrics are unchanged by the model
        np.testing.assert_allclose(ds["dte_std"].values.reshape(-1),
                                   [float(e["dte_std"]) for e in expected], rtol=1e-13)
    # the lives are those of loaded bearings: hours, not the infinite life of an idle one
    L = vals[:, [header.index(n) for n in life if n.endswith("_L10h")]]
    assert np.all((L > 1.0) & (L < 1e12))


@pytest.mark.slow  # builds the rolling-bearing rig (~10 s quiet), the command's figures
def test_run_writes_the_life_metrics(rig, tmp_path, monkeypatch, capsys):
    path, case, model = rig
    res = _stand_in(model)
    monkeypatch.setattr(jg.solve, "simulate", lambda model, man, **kw: res)
    out = _cli(monkeypatch, tmp_path, capsys, model, "run", str(path), "--out", "o", "--quiet")
    expected = jg.summarize(res, model)
    assert life_names_of(expected) == _life_names()  # summarize's own names, in file order
    _check_files(tmp_path / "o", [expected], case)
    L = min(float(expected[f"bearing{i}_L10h"]) for i in range(1, 5))
    assert out.splitlines()[0].split()[-2:] == ["min", "[h]"]
    np.testing.assert_allclose(float(out.splitlines()[1].split()[-1]), L, rtol=1e-3)


@pytest.mark.slow  # as above
def test_sweep_writes_the_life_metrics(rig, tmp_path, monkeypatch, capsys):
    path, case, model = rig
    overloads = (0.0, 10.0)
    rs = [_stand_in(model, shift=g / 10.0) for g in overloads]
    batched = jax.tree.map(lambda *a: jnp.stack(a), *rs)
    summ = {k: jnp.stack([jg.summarize(r)[k] for r in rs]) for k in jg.SUMMARY_NAMES}
    sw = jg.Sweep(overload_g=jnp.asarray(overloads), summary=summ, responses=batched)
    # the library's sweep summarises without the model (no life metrics): the command adds them
    monkeypatch.setattr(sys.modules["jaxgear.sweep"], "sweep", lambda model, **kw: sw)
    _cli(monkeypatch, tmp_path, capsys, model, "sweep", str(path), "--overloads", "0,10",
         "--out", "s", "--quiet")
    _check_files(tmp_path / "s", [jg.summarize(r, model) for r in rs], case)


def test_summary_files_carry_given_life_metrics(tmp_path):
    """summary_rows / write_summary_csv / response_to_xarray on a synthetic response whose
    summary holds life metrics for bearings 2 and 4 (as for a model with two rolling
    bearings): the columns follow the summary names, with their units, values round-trip."""
    from jaxgear import cli

    res = synthetic_response()
    life = {"bearing2_L10h": 1234.5, "bearing2_L10r": 1100.25,
            "bearing2_contact_stress_max": 1.5e9, "bearing4_L10h": 98765.0,
            "bearing4_L10r": 87654.0, "bearing4_contact_stress_max": 0.9e9}
    summary = {**jg.summarize(res), **{k: jnp.asarray(v) for k, v in life.items()}}
    rows = jg.io.summary_rows(summary, [5.0])
    jg.io.write_summary_csv(tmp_path / "summary.csv", rows)
    with open(tmp_path / "summary.csv", newline="") as fh:
        header, units, row = list(csv.reader(fh))
    assert header == ["overload_g", *jg.SUMMARY_NAMES, *life]
    assert units[-6:] == ["h", "h", "Pa", "h", "h", "Pa"]
    assert [float(v) for v in row[-6:]] == list(life.values())
    ds = jg.io.response_to_xarray(res, overload_g=5.0, summary=summary)
    for k, v in life.items():
        assert ds[k].attrs["units"] == LIFE_UNITS[k.split("_", 1)[1]]
        assert float(ds[k].values[0]) == v
    assert "bearing 4" in ds["bearing4_L10h"].attrs["long_name"]
    # a summary without life metrics keeps the old layout; a row missing one is refused
    assert list(jg.io.summary_rows(jg.summarize(res), [5.0])[0])[1:] == list(jg.SUMMARY_NAMES)
    short = {k: v for k, v in rows[0].items() if k != "bearing2_L10r"}
    with pytest.raises(ValueError, match="bearing2_L10r"):
        jg.io.write_summary_csv(tmp_path / "bad.csv", [rows[0], short])
    # the printed table ends with the shortest L10h
    table = cli._table(jg.io.summary_rows(summary, [5.0]), [f"b{i}" for i in range(1, 5)])
    head, body = table.splitlines()
    assert head.endswith("L10h min [h]") and body.split()[-1] == "1234"


def test_life_names_units_and_order():
    names = ["bearing2_contact_stress_max", "dte_std", "bearing10_L10h", "bearing2_L10h",
             "bearing2_L10r", "bearing1_L10h_mission"]
    assert life_names_of(names) == ("bearing2_L10h", "bearing2_L10r",
                                    "bearing2_contact_stress_max", "bearing10_L10h")
    for n, u in (("bearing3_L10h", "h"), ("bearing3_L10r", "h"),
                 ("bearing3_contact_stress_max", "Pa")):
        assert jg.io.summary_units(n) == u
        assert "bearing 3 (B3)" in jg.io.summary_description(n, ["B1", "B2", "B3", "B4"])
        assert jg.io.summary_label(n).startswith("bearing 3 ")


@pytest.mark.slow  # one real solve of the rolling-bearing rig, compile included (315 s under
# load 12-17 on the shared 2-core machine; not timed on a quiet one)
def test_run_life_metrics_of_a_real_solve(rig, tmp_path, monkeypatch, capsys):
    path, case, model = rig
    from jaxgear import cli, io

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(io, "enable_compilation_cache", lambda path=None: None)
    args = ["--duration", "0.005", "--transient", "0.005"]
    assert cli.main(["run", str(path), "--overload", "10", "--out", "o", "--quiet", *args]) == 0
    st = case.settings
    # throw=False as the command does: the same compiled program (one compilation)
    res = jg.simulate(model, jg.LevelFlight(10 * jg.G0), duration=0.005, transient=0.005,
                      sample_rate=st.sample_rate, throw=False)
    assert res.result == jg.RESULTS.successful
    _check_files(tmp_path / "o", [jg.summarize(res, model)], case)
