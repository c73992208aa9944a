"""A real study split across two `jax.distributed` processes equals the single-process run.

`jaxgear study SPEC.toml --distributed` on two local CPU processes (the coordinator on
127.0.0.1, `JAX_COORDINATOR_ADDRESS` / `JAX_NUM_PROCESSES` / `JAX_PROCESS_ID`, as on a
cluster without a manager; docs/scale-out.md) against `jaxgear study SPEC.toml` in one
process: the coarse AGB model, two uncertain parameters, 4 chunks at two overloads. Each
process computes its chunks (2 rounds of 2) and process 0 writes the store and prints the
report. The mechanics (dealing, resume, refusal of another study's store) are checked on a
closed-form model in `tests/test_sweep.py`; this checks the gearbox solve behind them.
"""

import os
import pathlib
import socket
import subprocess
import sys

import h5netcdf
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

SPEC = """
[study]
case = "agb_linear"
mesh_size_mm = 40
overloads_g = [-40, 20]
n = 4
chunk_size = 1
seed = 3
store = "{store}"
metrics = ["bearing1_radial_mean", "bearing3_radial_mean", "dte_mean", "dte_std"]
duration_s = 0.0015
transient_s = 0.0015

[parameters."mesh.te_amplitude1"]
distribution = "uniform"
low = 2.0
high = 5.5
unit = "um"

[parameters."bearing1.k_radial"]
distribution = "uniform"
low = 3e8
high = 6e8
"""

CLI = "import sys; from jaxgear.cli import main; sys.exit(main(sys.argv[1:]))"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # builds the coarse model and compiles the solve in three processes (~3 min)
def test_two_process_gearbox_study_equals_single_process(tmp_path):
    for name in ("single", "multi"):
        (tmp_path / f"{name}.toml").write_text(SPEC.format(store=f"{name}.nc"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("XLA_FLAGS", None)
    # one process first (it condenses the casing into the cache the other two then read)
    single = subprocess.run([sys.executable, "-c", CLI, "study", "single.toml"], cwd=tmp_path,
                            env=env, capture_output=True, text=True, timeout=1500, check=False)
    assert single.returncode == 0, single.stderr[-3000:]
    dist = {"JAX_COORDINATOR_ADDRESS": f"127.0.0.1:{_free_port()}", "JAX_NUM_PROCESSES": "2"}
    procs = [subprocess.Popen([sys.executable, "-c", CLI, "study", "multi.toml", "--distributed"],
                              cwd=tmp_path, env={**env, **dist, "JAX_PROCESS_ID": str(i)},
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    outs = [p.communicate(timeout=1500) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    # process 0 reports (the same report as the single process), process 1 stays quiet
    # (Gloo's own "[Gloo] Rank i is connected ..." line aside)
    out0, out1 = ("".join(ln for ln in o.splitlines(keepends=True) if not ln.startswith("[Gloo]"))
                  for o, _ in outs)
    assert "bearing1_radial_mean:" in out0 and out1 == ""
    assert out0 == single.stdout
    assert "study: chunk 4/4 written" in outs[0][1] and "study: chunk" not in outs[1][1]
    with h5netcdf.File(tmp_path / "single.nc", "r") as f, \
            h5netcdf.File(tmp_path / "multi.nc", "r") as g:
        assert dict(f.attrs) == dict(g.attrs)  # the same study (fingerprint, spec)
        assert set(f.variables) == set(g.variables)
        np.testing.assert_array_equal(g.variables["status"][...], 1)
        for k in f.variables:
            a, b = np.asarray(f.variables[k][...]), np.asarray(g.variables[k][...])
            if a.dtype.kind == "f":  # the same program on the same cases: equal to rounding
                np.testing.assert_allclose(b, a, rtol=1e-12, atol=0, err_msg=k)
            else:
                np.testing.assert_array_equal(b, a, err_msg=k)
        # and the cases really differ (the parameters and the overloads act)
        b1 = np.asarray(f.variables["bearing1_radial_mean"][...])
        assert np.all(np.abs(b1[:, 0] - b1[:, 1]) > 1.0)
