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


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """One cache folder for the module: the coarse casing is condensed once."""
    return tmp_path_factory.mktemp("jaxgear-cache")


def _run(args, tmp_path, cache, timeout=600):
    env = dict(os.environ, JAXGEAR_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "jaxgear.cli", *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


@pytest.fixture
def cli_main(tmp_path, monkeypatch, capsys, cache_dir):
    """`jaxgear ARGS` in-process (no JAX import per call; compiled programs shared in-process).

    The persistent compilation cache stays off here: it is global JAX state and would outlive
    the test (the subprocess tests check it).
    """
    from jaxgear import cli, io

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAXGEAR_CACHE", str(cache_dir))
    monkeypatch.setattr(io, "enable_compilation_cache", lambda path=None: None)

    def run(*args):
        code = cli.main(list(args))
        cap = capsys.readouterr()
        return code, cap.out, cap.err

    return run


def _check_outputs(out: pathlib.Path, n_cases: int, pngs):
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["overload_g", *jg.SUMMARY_NAMES]
    assert rows[1] == ["g", *(jg.io.summary_units(n) for n in jg.SUMMARY_NAMES)]  # units row
    vals = np.array(rows[2:], dtype=float)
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
        assert list(ds.bearing.values) == [f"bearing{i}" for i in range(1, 5)]  # the case's names
        # the summary conventions on a real run: rms² = mean² + std²
        for n in jg.SUMMARY_NAMES:
            if n.endswith("_std"):
                b = n[:-4]
                np.testing.assert_allclose(ds[b + "_rms"].values ** 2,
                                           ds[b + "_mean"].values ** 2 + ds[n].values ** 2,
                                           rtol=1e-9, atol=1e-300)
    for name in pngs:
        with Image.open(out / f"{name}.png") as img:
            img.verify()
            assert img.format == "PNG"
    assert not [p for p in out.parent.iterdir() if ".partial-" in p.name]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".jaxgear-outputs", "results.nc", "summary.csv", *(f"{n}.png" for n in pngs)])


@pytest.mark.slow  # two fresh subprocess runs, compile included (~45 s)
def test_run_builtin_end_to_end_twice_cached_and_no_stale_files(tmp_path, cache_dir):
    import time

    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "notes.txt").write_text("mine")  # not jaxgear's: kept
    (tmp_path / "res" / "sweep_mesh.png").write_text("stale")  # as if from an earlier sweep
    (tmp_path / "res" / ".jaxgear-outputs").write_text("sweep_mesh.png\n")
    args = ["run", "centrifuge_rig_linear", "--overload", "-5", "--out", "res", *SHORT]
    t0 = time.perf_counter()
    r = _run(args, tmp_path, cache_dir)
    t1 = time.perf_counter()
    assert r.returncode == 0, r.stderr[-3000:]
    r = _run(args, tmp_path, cache_dir)  # the same case again: compiled programs from the cache
    t2 = time.perf_counter()
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "res" / "notes.txt").read_text() == "mine"
    (tmp_path / "res" / "notes.txt").unlink()
    # the earlier sweep's figure is gone: only this run's files are left
    _check_outputs(tmp_path / "res", 1, ("time_histories", "spectra", "bearing_loads"))
    assert "bearing1 rad [kN]" in r.stdout and "[1/4] building" in r.stderr
    assert "\r" not in r.stderr and "%|" not in r.stderr  # no progress bar when not a terminal
    # the persistent compilation cache was used and filled (times are reported, not asserted)
    assert any((cache_dir / "jax-compilation").iterdir())
    print(f"first run {t1 - t0:.1f} s, second run {t2 - t1:.1f} s")


@pytest.mark.slow  # a second end-to-end subprocess run (the run e2e test stays fast)
def test_sweep_example_case_end_to_end(tmp_path, cache_dir):
    case = ROOT / "examples" / "helical_reducer.toml"
    r = _run(["sweep", str(case), "--overloads", "-10:10:10", "--out", "sw", "--quiet",
              "--duration", "0.005", "--transient", "0.002"], tmp_path, cache_dir)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr == ""  # --quiet: no progress
    _check_outputs(tmp_path / "sw", 3, ("sweep_bearing_loads", "sweep_mesh"))
    rows = jg.io.read_summary_csv(tmp_path / "sw" / "summary.csv")  # skips the units row
    assert [row["overload_g"] for row in rows] == [-10.0, 0.0, 10.0]


def _bad(tmp_path, old, new, case=None):
    text = case_to_toml(case or jg.cases.centrifuge_rig_linear())
    assert old in text
    (tmp_path / "bad.toml").write_text(text.replace(old, new, 1))
    return "bad.toml"


def _mesh_case(path):
    import dataclasses

    rig = jg.cases.centrifuge_rig_linear()
    casing = jg.MeshCasing(path=path, bore_node_sets=("b1", "b2", "b3", "b4"),
                           measurement_node_set="accel", fixed_node_set="feet")
    return dataclasses.replace(rig, casing=casing)


MODS = {
    "BAD": ('name = "centrifuge_rig_linear"', 'name = "centrifuge_rig_linear"\ncolour = "red"', None),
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
        (["run", "centrifuge_rig", "--duration", "-1"], r"built-in case 'centrifuge_rig': --duration -1: must be a finite number > 0"),
        (["run", "agb", "--mesh-size", "0"], r"built-in case 'agb': --mesh-size 0: must be a finite number > 0"),
        (["sweep", "centrifuge_rig", "--overloads", "10:0:5"], r"--overloads '10:0:5': the step 5 g does not lead"),
        (["sweep", "centrifuge_rig", "--overloads", "a:b"], r"--overloads 'a:b': expected start:stop:step"),
        (["run", "centrifuge_rig", "--load-factor", "0,5"], r"--load-factor '0,5': expected three numbers nx,ny,nz in g"),
        (["run", "centrifuge_rig", "--load-factor", "0,nan,1"], r"--load-factor '0,nan,1': expected three numbers"),
        (["run", "centrifuge_rig", "--overload", "inf"], r"--overload inf: expected a finite number of g"),
    ],
)
def test_bad_input_one_line_nonzero_no_output(tmp_path, monkeypatch, capsys, args, expected):
    # in-process (each check fails before any compile; a subprocess per case would cost the
    # JAX import each time); the subprocess path is covered by the end-to-end tests
    import re

    from jaxgear import cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAXGEAR_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(jg.io, "enable_compilation_cache", lambda path=None: None)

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


@pytest.mark.slow  # its own compile of a failing run (~20 s)
def test_solver_failure(tmp_path, cli_main):
    # in-process: the compile is the cost either way, the JAX import is saved
    case = _bad(tmp_path, "max_steps = 200000", "max_steps = 5")
    code, _, err = cli_main("run", case, "--out", "o", "--quiet", *SHORT)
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
    assert "docs/index.md" not in out and "docs/api/index.md" not in out  # references point at docs/
    assert jg.load_case(tmp_path / "builtin" / "agb.toml") == jg.cases.agb()
    assert cli.parse_overloads("-50:50:10") == [-50.0 + 10 * i for i in range(11)]
    assert cli.parse_overloads("-5,0,2.5") == [-5.0, 0.0, 2.5]


def test_jaxgear_warnings_printed_once(capsys):
    # the CLI prints each distinct jaxgear warning once, as one line, whatever the filters
    import warnings

    from jaxgear import cli
    from jaxgear.metrics import check_sample_rate

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # as under pytest: the CLI must still only print
        with cli._warnings_once():
            for _ in range(3):
                assert check_sample_rate(2000.0, 425.0) is False
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxgear: warning: sample rate 2000 Hz"), err


@pytest.mark.parametrize(("overload", "label"), [("1e4", "10000"), ("1e6", "1e+06")])
def test_validity_guards_exit_3_one_line_no_output(tmp_path, cli_main, overload, label):
    # far outside the model's range: a one-line solver failure naming the overload and the
    # quantity, exit 3, no output folder, and nothing non-finite ever written
    code, out, err = cli_main("run", "centrifuge_rig_linear", "--overload", overload, "--out", "o",
                              *SHORT)
    lines = err.strip().splitlines()
    assert code == 3, err
    assert lines[-1].startswith(f"jaxgear: error: built-in case 'centrifuge_rig_linear': solver failure "
                                f"at overload {label} g: the "), err
    assert any(q in lines[-1] for q in ("centre-distance offset", "centre distance",
                                        "non-finite", "negative")), err
    assert sum(ln.startswith("jaxgear: error:") for ln in lines) == 1
    assert "Traceback" not in err and "%|" not in err and out == ""
    assert not (tmp_path / "o").exists()
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name]


def test_check_result_names_each_range(tmp_path):
    """The adapter on synthetic responses: each validity range gives its own one-line reason."""
    import dataclasses

    import _synthetic as syn
    import jax.numpy as jnp

    from jaxgear import cli

    case = jg.cases.centrifuge_rig()
    m_n = case.gear_pair.module_n
    ok = syn.response()
    ok = dataclasses.replace(ok, mesh={**ok.mesh, "center_distance_offset": jnp.zeros(syn.T)})
    cli.check_result(ok, ["overload 0 g"], "rig", case)  # in range: no error

    def failing(**mesh):
        r = dataclasses.replace(ok, mesh={**ok.mesh, **mesh})
        with pytest.raises(cli.CLIError) as e:
            cli.check_result(r, ["overload 7 g"], "rig", case)
        assert e.value.code == cli.EXIT_SOLVER
        msg = str(e.value)
        assert msg.startswith("rig: solver failure at overload 7 g: the ") and "\n" not in msg
        return msg

    da = jnp.full(syn.T, -0.07 * m_n)
    assert "centre-distance offset Δa reached" in failing(center_distance_offset=da)
    assert "mesh stiffness became negative" in failing(stiffness=jnp.full(syn.T, -1.0))
    assert "contact length became negative" in failing(contact_length=jnp.full(syn.T, -1e-3))
    assert "backlash half gap became negative" in failing(backlash=jnp.full(syn.T, -1e-6))
    nan = jnp.full(syn.T, jnp.nan)
    assert "mesh contact stress became non-finite" in failing(contact_stress=nan)
    # the first cause wins: a range violation before the NaN it led to, NaN before the step
    # limit it led to; unreached samples (inf) of a failed solve leave the solver's reason
    assert "Δa reached" in failing(center_distance_offset=da.at[5:].set(jnp.nan), stiffness=nan)
    import diffrax as dfx

    stuck = dataclasses.replace(ok, result=dfx.RESULTS.max_steps_reached,
                                q=ok.q.at[9:].set(jnp.nan))
    with pytest.raises(cli.CLIError, match="the step limit settings.max_steps"):
        cli.check_result(stuck, ["overload 7 g"], "rig", case)
    diverged = dataclasses.replace(stuck, q_static=ok.q_static.at[0].set(jnp.nan))
    with pytest.raises(cli.CLIError, match="the static equilibrium became non-finite"):
        cli.check_result(diverged, ["overload 7 g"], "rig", case)


def test_version_and_help_do_not_import_jax(tmp_path):
    code = (
        "import sys\n"
        "from jaxgear import cli\n"
        "for args in (['--version'], ['--help'], ['run', '--help']):\n"
        "    try:\n"
        "        cli.main(args)\n"
        "    except SystemExit as e:\n"
        "        assert e.code == 0, e.code\n"
        "print('JAX_IMPORTED' if 'jax' in sys.modules else 'NO_JAX')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, env=dict(os.environ, PYTHONPATH=str(ROOT)), check=False)
    assert r.returncode == 0, r.stderr
    assert f"jaxgear {jg.__version__}" in r.stdout and "--load-factor" in r.stdout
    assert r.stdout.strip().endswith("NO_JAX"), r.stdout[-500:]


def test_subcommand_registry():
    from jaxgear import cli

    names = [c.name for c in cli.SUBCOMMANDS]
    assert names[:3] == ["run", "sweep", "cases"]
    assert all(isinstance(c, cli.Subcommand) for c in cli.SUBCOMMANDS)
    assert cli.parse_load_factor("0,0,5") == (0.0, 0.0, 5.0)


@pytest.mark.slow  # two in-process runs at different load factors (~30 s)
def test_load_factor_vector_against_overload(tmp_path, cli_main):
    """--load-factor 0,0,5 loads the bearings axially with 5x what 1 g along x loads them
    radially (Σ bearing forces balance the rotor's inertia), and is recorded in results.nc."""

    def sums(out):
        (row,) = jg.io.read_summary_csv(tmp_path / out / "summary.csv")
        return {c: sum(row[f"bearing{i}_{c}_mean"] for i in range(1, 5)) for c in "xyz"}, row

    runs = {}
    for name, flags in (("g0", ["--overload", "0"]), ("g1", ["--load-factor", "1,0,0"]),
                        ("z5", ["--load-factor", "0,0,5"])):
        code, _, err = cli_main("run", "centrifuge_rig_linear", *flags, "--out", name, "--quiet",
                                *SHORT)
        assert code == 0, err
        runs[name] = sums(name)
    (s0, _), (s1, r1), (s5, r5) = runs["g0"], runs["g1"], runs["z5"]
    m_g = s1["x"] - s0["x"]  # rotor weight, N (sign of the bearing-load convention)
    assert abs(m_g) > 1.0
    np.testing.assert_allclose(s5["z"] - s0["z"], 5.0 * m_g, rtol=2e-2)
    np.testing.assert_allclose(s5["x"], s0["x"], atol=2e-2 * abs(m_g))  # nothing along x
    assert r1["overload_g"] == 1.0 and r5["overload_g"] == 0.0
    with xr.open_dataset(tmp_path / "z5" / "results.nc") as ds:
        assert list(ds.attrs["load_factor_g"]) == [0.0, 0.0, 5.0]


def test_lazy_package_exports():
    """The lazy jaxgear/__init__: every public name resolves, and importing the submodule
    `jaxgear.sweep` does not shadow the function `jg.sweep`."""
    import importlib

    import jaxgear.sweep  # noqa: F401

    assert callable(jg.sweep) and jg.sweep.__module__ == "jaxgear.sweep"
    for name in jg.__all__:
        assert getattr(jg, name) is not None, name
    assert jg.Sweep is importlib.import_module("jaxgear.sweep").Sweep
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        jg.nonsense  # noqa: B018


def test_study_subcommand_is_wired(tmp_path, monkeypatch, capsys):
    """`jaxgear study` reaches the study command: a missing spec is one line, exit 2."""
    from jaxgear import cli

    monkeypatch.chdir(tmp_path)
    code = cli.main(["study", "missing.toml"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "missing.toml" in err
    assert not any(tmp_path.iterdir())
