"""The test processes' guard against Linux's per-process limit on memory mappings
(`tests/conftest.py`): compiled CPU programs hold mappings until JAX's caches are cleared.

These check the facts the guard and `docs/solver.md` rest on, for the installed jax: that each
compiled program adds a few mappings and that `jax.clear_caches()` gives them back. If a jax
release stops holding mappings per program, the first test fails and the guard (and the
docs' paragraph) can go.
"""

import gc
import sys

import jax
import jax.numpy as jnp
import pytest
from conftest import _map_count

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="/proc/self/maps is Linux's")

N = 100


def _compile_many(n):
    fs = []
    for i in range(n):
        f = jax.jit(lambda x, i=i: jnp.sin(x) * i + jnp.cos(x) ** 2)
        f(jnp.ones(3)).block_until_ready()
        fs.append(f)
    return fs


def test_compiled_programs_hold_mappings_until_the_caches_are_cleared():
    jax.clear_caches()
    gc.collect()
    m0 = _map_count()
    fs = _compile_many(N)
    per_program = (_map_count() - m0) / N
    assert 2.0 < per_program < 6.0, per_program  # docs/solver.md: about 3.4 with jax 0.10.2
    del fs
    jax.clear_caches()
    gc.collect()
    left = _map_count() - m0
    assert left < 0.2 * per_program * N, (left, per_program)

