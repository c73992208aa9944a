"""A chunked study runs in fixed memory: peak RSS of 4 chunks within 10 % of 1 chunk.

Each run is a fresh subprocess (its own peak RSS, `resource.getrusage(RUSAGE_SELF)` at exit).
The closed-form model keeps a 100 000-line spectrum per case, so one chunk of 32 cases is
~26 MB of results: a study that kept its chunks in memory would grow by ~3 x 26 MB = 80 MB
(about a third of the baseline of a JAX process) from 1 to 4 chunks and fail the check.
"""

import os
import pathlib
import subprocess
import sys
import textwrap

ROOT = pathlib.Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent('''
    import resource, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from jaxgear.sampling import Uniform
    from jaxgear.study import FunctionModel, study

    F = 100_000

    def fn(v, og):
        return {"y": v["a"] * og, "spec": jnp.linspace(0.0, 1.0, F) * v["a"]}

    model = FunctionModel(fn, parameters=("a",), metrics=("y",), spectra=("spec",),
                          frequencies=tuple(float(i) for i in range(F)))
    chunks = int(sys.argv[1])
    res = study(model, {"a": Uniform(0.0, 1.0)}, n=32 * chunks, chunk_size=32,
                store=sys.argv[2], spectra=["spec"])
    assert res.complete and res.status.shape == (32 * chunks, 1)
    print("MAXRSS_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
''')


def _peak_kb(tmp_path, chunks: int) -> int:
    p = tmp_path / "mem.py"
    p.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("XLA_FLAGS", None)
    r = subprocess.run([sys.executable, str(p), str(chunks), str(tmp_path / f"s{chunks}.nc")],
                       env=env, capture_output=True, text=True, timeout=600, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    return int(r.stdout.split("MAXRSS_KB")[1].split()[0])


def test_peak_memory_does_not_grow_with_the_number_of_chunks(tmp_path):
    one = _peak_kb(tmp_path, 1)
    four = _peak_kb(tmp_path, 4)
    assert four <= 1.10 * one, (one, four)
    # the store really holds the four chunks' spectra (so they were produced and written)
    assert (tmp_path / "s4.nc").stat().st_size > 3.5 * 32 * 100_000 * 8
