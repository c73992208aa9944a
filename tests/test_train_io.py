"""Gear trains through the outputs and the command line: per-mesh summary names in
summary.csv (units and descriptions of the mesh they name), a `mesh` dimension in results.nc,
`jaxgear run` and `jg.sweep` on a train."""

import csv
import dataclasses

import numpy as np
import pytest
from _train_fixtures import idler_train

import jaxgear as jg
from jaxgear import io
from jaxgear.metrics import MESH_METRIC_NAMES, mesh_names_of, summary_names


def test_per_mesh_summary_rows_csv_units_and_descriptions(tmp_path):
    names = summary_names(6, mesh_names=("m1", "m2"))
    assert mesh_names_of(names) == ("m1", "m2") and mesh_names_of(summary_names(4)) == ()
    summary = {n: float(i + 1) for i, n in enumerate(names)}
    rows = io.summary_rows(summary, [2.0])
    io.write_summary_csv(tmp_path / "s.csv", rows)
    with open(tmp_path / "s.csv", newline="") as fh:
        header, units = next(csv.reader(fh)), None
        fh.seek(0)
        r = list(csv.reader(fh))
        units = r[1]
    assert tuple(header) == ("overload_g", *names)
    for n, u in zip(header[1:], units[1:]):
        if n.startswith(("mesh_m1_", "mesh_m2_")):
            base = next(b for b in MESH_METRIC_NAMES if n.endswith("_" + b.removeprefix("mesh_")))
            assert u == io.summary_units(base)
            assert io.summary_description(n).endswith(f"mesh {n.split('_')[1]}")
    # the two-shaft names and units are unchanged
    assert header[1: 1 + len(summary_names(6))] == list(summary_names(6))


def _small_idler():
    t = idler_train(teeth=(23, 40, 57), gammas=(0.0, 0.0))
    return dataclasses.replace(t, settings=dataclasses.replace(t.settings, duration=0.01,
                                                               transient=0.005))


@pytest.mark.slow
def test_cli_run_train_file(tmp_path):
    """Measured ~40 s on the shared 2-core machine (rigid-ground idler train, ISO stiffness,
    a CLI run of its train file, with its figures)."""
    from jaxgear.casefile import train_to_toml
    from jaxgear.cli import main

    t = _small_idler()
    f = tmp_path / "idler.toml"
    f.write_text(train_to_toml(t))
    out = tmp_path / "run"
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 0
    import xarray as xr

    ds = xr.open_dataset(out / "results.nc")
    assert list(ds["mesh"].values) == ["m1", "m2"]
    assert list(ds["bearing"].values) == [b.name for b in t.bearings]
    assert ds["mesh_force_normal"].dims[-2:] == ("time", "mesh")
    rows = io.read_summary_csv(out / "summary.csv")
    assert "mesh_m2_dte_rms" in rows[0]
    # every bearing by name too (the same value as its number), and the figures of a train
    for i, b in enumerate(t.bearings, start=1):
        assert rows[0][f"bearing_{b.name}_radial_mean"] == rows[0][f"bearing{i}_radial_mean"]
    from PIL import Image

    for fig in jg.plot.RUN_FIGURES:
        with Image.open(out / f"{fig}.png") as img:
            assert img.format == "PNG"
    # the idler passes the force on: both meshes carry the same mean normal force
    fn = ds["mesh_force_normal"].mean("time").values.ravel()
    assert fn[1] == pytest.approx(fn[0], rel=2e-2)
    assert rows[0]["mesh_m1_force_normal_mean"] == pytest.approx(fn[0], rel=1e-9)


@pytest.mark.slow
def test_sweep_over_overload_on_a_train():
    """Measured ~40 s (the same train, a three-point overload sweep in one program)."""
    model = jg.build(_small_idler())
    sw = jg.sweep(model, accel_g=np.array([-5.0, 0.0, 5.0]), duration=0.01, transient=0.005)
    s = sw.summary
    for m in ("m1", "m2"):
        assert np.asarray(s[f"mesh_{m}_force_normal_mean"]).shape == (3,)
    # the transmitted torque does not depend on the overload: the mean normal forces stay
    # within a few per cent of each other while the bearing loads change
    fn = np.asarray(s["mesh_m1_force_normal_mean"])
    assert np.ptp(fn) < 0.05 * fn.mean()
    r = np.asarray(s["bearing3_radial_mean"])
    assert np.ptp(r) > 0.0
