"""The float32 switch (docs/scale-out.md#accelerators-and-precision): a model built in float64
and cast by `jaxgear.study.as_float32` solves its static equilibrium and a short simulation in
float32, with displacements close to float64's.

`as_float32` changes the process-wide `jax_enable_x64` setting, so the check runs in a fresh
Python process.
"""

import json
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import dataclasses, json, jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np, jaxgear as jg
    from jaxgear.study import as_float32
    case = jg.cases.agb_linear()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=0.04))
    m = jg.build(case)
    q64, r64 = jg.static_equilibrium(m, jg.LevelFlight(0.0), throw=False)
    q64 = np.asarray(q64)
    s64 = jg.summarize(jg.simulate(m, jg.LevelFlight(0.0), duration=0.002, transient=0.002))
    s64 = {k: float(v) for k, v in s64.items()}
    m32 = as_float32(m)
    q32, r32 = jg.static_equilibrium(m32, jg.LevelFlight(0.0), throw=False)
    res = jg.simulate(m32, jg.LevelFlight(0.0), duration=0.002, transient=0.002, throw=False)
    s32 = jg.summarize(res)
    print(json.dumps(dict(
        ok64=jg.result_message(r64) is None, ok32=jg.result_message(r32) is None,
        sim32=jg.result_message(res.result) is None, dtype=str(q32.dtype),
        err=float(np.max(np.abs(np.asarray(q32, dtype=float) - q64)) / np.max(np.abs(q64))),
        load_err=abs(float(s32["bearing1_radial_mean"]) / s64["bearing1_radial_mean"] - 1))))
""")


@pytest.mark.slow
def test_float32_statics_and_simulation_converge(tmp_path):
    out = subprocess.run([sys.executable, "-c", SCRIPT], check=False, capture_output=True, text=True,
                         timeout=900, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["ok64"] and r["dtype"] == "float32"
    # the root find's tolerance follows the arithmetic (float32 would otherwise never converge)
    assert r["ok32"] and r["sim32"]
    assert r["err"] < 1e-4  # measured 1.6e-6 on the coarse AGB at 0 g
    assert r["load_err"] < 1e-4
