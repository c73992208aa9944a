"""The `jaxgear` command end to end (subprocesses), and its one-line errors on bad input."""

import csv
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr
from PIL import Image

import jaxgear as jg
from jaxgear.casefile import case_to_toml

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHORT = ["--duration", "0.005", "--transient", "0.002", "--mesh-size", "40"]


def _run(args, tmp_path, timeout=600):
    env = dict(os.environ, JAXGEAR_CACHE=os.environ.get("JAXGEAR_CACHE", str(tmp_path / "cache")))
    return subprocess.run([sys.executable, "-m", "jaxgear.cli", *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _check_outputs(out: pathlib.Path, n_cases: int, pngs):
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["overload_g", *jg.SUMMARY_NAMES]
    vals = np.array(rows[1:], dtype=float)
    assert vals.shape == (n_cases, 1 + len(jg.SUMMARY_NAMES)) and np.all(np.isfinite(vals))
    with xr.open_dataset(out / "results.nc") as ds:
        for d in ("overload_g", "time", "frequency", "bearing", "component", "axis"):
            assert d in ds.sizes, d
        assert ds.sizes["overload_g"] == n_cases and ds.sizes["bearing"] == 4
        assert ds.bearing_load.attrs["units"] == "N" and ds.time.attrs["units"] == "s"
        assert "jaxgear_version = 1" in ds.attrs["case_toml"]
        np.testing.assert_allclose(ds.overload_g.values, vals[:, 0])
        np.testing.assert_allclose(ds.dte_mean.values, vals[:, 1 + jg.SUMMARY_NAMES.index("dte_mean")], rtol=1e-12)
        assert np.all(np.isfinite(ds.mesh_dte.values))
    for name in pngs:
        with Image.open(out / f"{name}.png") as img:
            img.verify()
            assert img.format == "PNG"
    assert not [p for p in out.parent.iterdir() if ".partial-" in p.name]


def test_run_builtin_end_to_end(tmp_path):
    r = _run(["run", "centrifuge_rig", "--overload", "-5", "--out", "res", *SHORT], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    _check_outputs(tmp_path / "res", 1, ("time_histories", "spectra", "bearing_loads"))
    assert "B1 rad [kN]" in r.stdout and "[1/4] building" in r.stderr


def test_sweep_example_case_end_to_end(tmp_path):
    case = ROOT / "examples" / "helical_reducer.toml"
    r = _run(["sweep", str(case), "--overloads", "-10:10:10", "--out", "sw", "--quiet",
              "--duration", "0.005", "--transient", "0.002"], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr == ""  # --quiet: no progress
    _check_outputs(tmp_path / "sw", 3, ("sweep_bearing_loads", "sweep_mesh"))
    with open(tmp_path / "sw" / "summary.csv") as fh:
        assert [float(row["overload_g"]) for row in csv.DictReader(fh)] == [-10.0, 0.0, 10.0]


def _bad(tmp_path, old, new, case=None):
    text = case_to_toml(case or jg.cases.centrifuge_rig())
    assert old in text
    (tmp_path / "bad.toml").write_text(text.replace(old, new, 1))
    return "bad.toml"


def _mesh_case(path):
    import dataclasses

    rig = jg.cases.centrifuge_rig()
    casing = jg.MeshCasing(path=path, bore_node_sets=("b1", "b2", "b3", "b4"),
                           measurement_node_set="accel", fixed_node_set="feet")
    return dataclasses.replace(rig, casing=casing)


MODS = {
    "BAD": ('name = "centrifuge_rig"', 'name = "centrifuge_rig"\ncolour = "red"', None),
    "UNIT": ("speed_rpm = 1500.0", "speed_rps = 25.0", None),
    "TYPE": ("power_kW = ", 'power_kW = "lots"\n# ', None),
    "GEOM": ("teeth1 = 17", "teeth1 = 5", None),
    "MESH": ("jaxgear_version", "jaxgear_version", "garbage.msh"),
    "NOMESH": ("jaxgear_version", "jaxgear_version", "nowhere.msh"),
}


@pytest.mark.parametrize(
    "args, expected",
    [
        (["run", "missing.toml"], r"jaxgear: error: missing.toml: no such case file, and not a built-in case"),
        (["run", "BAD"], r"jaxgear: error: bad.toml: unknown field\(s\) \['colour'\] in Case"),
        (["run", "UNIT"], r"jaxgear: error: bad.toml: operating.speed_rps: wrong unit: field 'speed' is given in rpm"),
        (["run", "TYPE"], r"jaxgear: error: bad.toml: operating.power_kW = 'lots': expected a number"),
        (["run", "GEOM"], r"jaxgear: error: bad.toml: gear_pair: pinion undercut"),
        (["run", "MESH"], r"jaxgear: error: bad.toml: casing.path: cannot read the file"),
        (["run", "NOMESH"], r"jaxgear: error: bad.toml: casing.path = 'nowhere.msh': no such file"),
        (["run", "centrifuge_rig", "--duration", "-1"], r"Settings.duration = -1.0: must be a finite number > 0"),
        (["run", "agb", "--mesh-size", "0"], r"BoxCasing.mesh_size = 0.0: must be a finite number > 0"),
        (["sweep", "centrifuge_rig", "--overloads", "10:0:5"], r"--overloads '10:0:5': the step 5 g does not lead"),
        (["sweep", "centrifuge_rig", "--overloads", "a:b"], r"--overloads 'a:b': expected start:stop:step"),
    ],
)
def test_bad_input_one_line_nonzero_no_output(tmp_path, monkeypatch, capsys, args, expected):
    # in-process (each check fails before any compile; a subprocess per case would cost the
    # JAX import each time); the subprocess path is covered by the end-to-end tests
    import re

    from jaxgear import cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAXGEAR_CACHE", str(tmp_path / "cache"))

    if args[1] in MODS:
        old, new, mesh = MODS[args[1]]
        args = [args[0], _bad(tmp_path, old, new, _mesh_case(mesh) if mesh else None), *args[2:]]
    (tmp_path / "garbage.msh").write_text("this is not a mesh\n")
    code = cli.main([*args, "--out", "o"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    errors = [ln for ln in lines if ln.startswith("jaxgear: error:")]
    assert code == 2, err
    assert len(errors) == 1 and lines[-1] == errors[0] and re.search(expected, errors[0]), err
    assert not (tmp_path / "o").exists()
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name]


def test_solver_failure(tmp_path, monkeypatch, capsys):
    # in-process: the compile is the cost either way, the JAX import is saved
    from jaxgear import cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAXGEAR_CACHE", str(tmp_path / "cache"))
    case = _bad(tmp_path, "max_steps = 200000", "max_steps = 5")
    code = cli.main(["run", case, "--out", "o", "--quiet", *SHORT])
    err = capsys.readouterr().err
    assert code == 3
    lines = err.strip().splitlines()
    assert lines and lines[-1].startswith("jaxgear: error: bad.toml: solver failure at overload 0 g: "
                                          "the step limit settings.max_steps = 5 was reached"), err
    assert not (tmp_path / "o").exists()


def test_help_and_cases(tmp_path, monkeypatch, capsys):
    from jaxgear import cli

    monkeypatch.chdir(tmp_path)
    for args in (["--help"], ["run", "--help"], ["sweep", "--help"], ["cases", "--help"]):
        with pytest.raises(SystemExit) as e:
            cli.main(args)
        assert e.value.code == 0 and "usage: jaxgear" in capsys.readouterr().out
    assert cli.main(["cases", "--save", "builtin"]) == 0
    out = capsys.readouterr().out
    assert "agb" in out and "centrifuge_rig" in out
    assert jg.load_case(tmp_path / "builtin" / "agb.toml") == jg.cases.agb()
    assert cli.parse_overloads("-50:50:10") == [-50.0 + 10 * i for i in range(11)]
    assert cli.parse_overloads("-5,0,2.5") == [-5.0, 0.0, 2.5]
