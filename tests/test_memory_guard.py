"""The test processes' guard against Linux's per-process limit on memory mappings
(`tests/conftest.py`): compiled CPU programs hold mappings until JAX's caches are cleared.

This checks the fact the guard and `docs/solver.md` rest on, for the installed jax: that each
compiled program adds a few mappings and that `jax.clear_caches()` gives them back. It runs in
a fresh interpreter, so that what the test process compiled before does not change the count.
If a jax release stops holding mappings per program, it fails, and the guard (and the docs'
paragraph) can go.
"""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="/proc/self/maps is Linux's")

PROBE = """
import gc, json
import jax, jax.numpy as jnp
def maps():
    with open("/proc/self/maps", "rb") as f:
        return f.read().count(b"\\n")
jnp.ones(3).block_until_ready()
m0 = maps()
fs = []
for i in range(100):
    f = jax.jit(lambda x, i=i: jnp.sin(x) * i + jnp.cos(x) ** 2)
    f(jnp.ones(3)).block_until_ready()
    fs.append(f)
m1 = maps()
del fs, f
jax.clear_caches()
gc.collect()
print(json.dumps({"added": m1 - m0, "left": maps() - m0}))
"""


def test_compiled_programs_hold_mappings_until_the_caches_are_cleared():
    p = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                       timeout=300, check=False)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.strip().splitlines()[-1])
    per_program = r["added"] / 100
    assert 2.0 < per_program < 6.0, r  # about 3 with jax 0.10.2 (docs/solver.md)
    assert r["left"] < 0.2 * r["added"], r
