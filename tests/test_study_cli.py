"""`jaxgear study SPEC.toml` (jaxgear/_cli_study.py) and study specifications (TOML).

The command is tested through its own `add_parser`/`run` in a small argparse harness (the
same calls `jaxgear.cli` makes); spec errors are checked to be one line naming the key, with
nothing written. The full run builds the coarse AGB model and compiles a solve (slow tier).
"""

import argparse

import numpy as np
import pytest

import jaxgear as jg
from jaxgear import _cli_study
from jaxgear.sampling import TruncatedNormal, Uniform
from jaxgear.study import read_spec

SPEC = """
[study]
case = "agb_linear"
mesh_size_mm = 40
overloads_g = [-50, 50]
n = 2
chunk_size = 2
seed = 4
store = "out.nc"
metrics = ["bearing1_radial_mean", "dte_mean"]
spectra = ["dte"]
duration_s = 0.002
transient_s = 0.002

[parameters."mesh.te_amplitude1"]
distribution = "truncnormal"
mean = 3.68
std = 0.6
low = 2.0
high = 5.5
unit = "um"

[parameters."mesh.mesh.backlash.b0"]
distribution = "uniform"
low = 60
high = 120
unit = "um"
"""


def _main(argv):
    p = argparse.ArgumentParser(prog="jaxgear")
    sub = p.add_subparsers(dest="command")
    _cli_study.add_parser(sub)
    args = p.parse_args(argv)
    return args.func(args)


def test_read_spec_converts_units_and_paths(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SPEC)
    s = read_spec(f)
    assert s.n == 2 and s.chunk_size == 2 and s.overloads_g == (-50.0, 50.0)
    assert s.store == str(tmp_path / "out.nc")
    assert s.settings == {"duration": 0.002, "transient": 0.002}
    assert s.case.casing.mesh_size == pytest.approx(0.04)
    assert s.parameters["mesh.te_amplitude1"] == TruncatedNormal(3.68e-6, 0.6e-6, 2e-6, 5.5e-6)
    b = s.parameters["mesh.mesh.backlash.b0"]
    assert isinstance(b, Uniform) and (b.low, b.high) == pytest.approx((60e-6, 120e-6))


@pytest.mark.parametrize("edit, match", [
    (("n = 2", "n = 0"), r"s.toml: study.n = 0 must be an integer >= 1"),
    (("low = 60", "low = 130"), r"parameters.'mesh.mesh.backlash.b0': Uniform: low=130.0 >= high=120.0"),
    (("distribution = \"uniform\"", "distribution = \"beta\""), r"distribution = 'beta': expected one of"),
    (("seed = 4", "seeds = 4"), r"unknown key\(s\) study.seeds"),
    (("unit = \"um\"\n\n[parameters.\"mesh.mesh", "unit = \"furlong\"\n\n[parameters.\"mesh.mesh"),
     r"unit = 'furlong'"),
    (("case = \"agb_linear\"", "case = \"nope.toml\""), r"study.case = 'nope.toml' is neither a built-in"),
])
def test_spec_errors_are_one_line_naming_the_key(tmp_path, edit, match):
    f = tmp_path / "s.toml"
    f.write_text(SPEC.replace(*edit))
    with pytest.raises(ValueError, match=match) as e:
        read_spec(f)
    assert "\n" not in str(e.value)


def test_cli_bad_parameter_exits_2_and_writes_nothing(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SPEC.replace("mesh.mesh.backlash.b0", "mesh.mesh.backlash.gap"))
    assert _main(["study", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxgear: error: study: unknown parameter 'mesh.mesh.backlash.gap'")
    assert "\n" not in err
    assert not (tmp_path / "out.nc").exists()
    # a distribution whose support leaves the valid range: a normal stiffness
    f.write_text(SPEC + '\n[parameters."bearing1.k_radial"]\ndistribution = "normal"\n'
                 'mean = 5e8\nstd = 5e7\n')
    assert _main(["study", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "the Normal support [-inf, inf] of 'bearing1.k_radial' leaves its valid range (0, inf]" in err
    assert not (tmp_path / "out.nc").exists()


@pytest.mark.slow
def test_cli_study_runs_and_resumes(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SPEC)
    assert _main(["study", str(f), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "bearing1_radial_mean:" in out and "rank correlation" in out
    res = jg.open_study(tmp_path / "out.nc")
    assert res.complete and np.all(res.status == 1)
    # the mean bearing load follows the overload (the +50 g and -50 g cases differ)
    b = res.metrics["bearing1_radial_mean"]
    assert np.all(np.isfinite(b)) and np.all(np.abs(b[:, 0] - b[:, 1]) > 1.0)
    # the DTE amplitude spectra (mean removed, as jaxgear.metrics.amplitude_spectrum): one
    # per case and overload, non-zero lines above 0 Hz
    ds = res.to_xarray()
    spec = ds["dte_spectrum"].values
    assert spec.shape[:2] == (2, 2) and ds["frequency"].values[0] == 0.0
    np.testing.assert_allclose(spec[:, :, 1:].max(axis=-1) > 0, True)
    ds.close()
    before = (tmp_path / "out.nc").read_bytes()
    assert _main(["study", str(f), "--quiet"]) == 0  # finished store: nothing recomputed
    assert (tmp_path / "out.nc").read_bytes() == before


def test_cli_distributed_bad_environment_exits_2(tmp_path, capsys, monkeypatch):
    f = tmp_path / "s.toml"
    f.write_text(SPEC)
    monkeypatch.setenv("JAX_NUM_PROCESSES", "two")
    assert _main(["study", str(f), "--distributed", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "jaxgear: error: JAX_NUM_PROCESSES='two' must be an integer"
    assert not (tmp_path / "out.nc").exists()
