"""Test-session set-up: float64, strict rank and dtype promotion, a temporary JAXGEAR_CACHE,
and session-scoped coarse models of the two built-in gearboxes on their linear bearings
(`agb_linear`, `centrifuge_rig_linear`; shared by all test files: the fast tier stays on linear
models, tests about rolling bearings build their own).

Tiers: the default run (`python -m pytest -n 2`, the README's command) deselects the tests
marked `slow` (full-size cases, long integrations, the heavy notebook); run them with
`python -m pytest -n 2 -m slow`, or everything with `-m "slow or not slow"`.
"""

import dataclasses
import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")

# One temporary casing cache for the whole session, shared by the xdist workers (they inherit
# the controller's environment; the cache writes are atomic). Tests never write to ~/.cache.
_OWNER = "JAXGEAR_TEST_CACHE_OWNER"
if "PYTEST_XDIST_WORKER" not in os.environ and _OWNER not in os.environ:
    os.environ["JAXGEAR_CACHE"] = tempfile.mkdtemp(prefix="jaxgear-test-cache-")
    os.environ[_OWNER] = str(os.getpid())


def pytest_unconfigure(config):
    if os.environ.get(_OWNER) == str(os.getpid()) and "PYTEST_XDIST_WORKER" not in os.environ:
        shutil.rmtree(os.environ.get("JAXGEAR_CACHE", ""), ignore_errors=True)


#: Resident-memory level (bytes) above which a test process drops JAX's compiled executables
#: after a test module (`JAXGEAR_TEST_RSS_LIMIT_GB`, default 8). Two slow-tier workers died
#: inside XLA in CI after ~30 min of accumulated compilations; clearing at module boundaries
#: bounds that growth. Set high: each clearing costs the recompilation of the session
#: fixtures' functions in the next module (at 3 GB it made the fast tier 1.7x slower).
RSS_LIMIT = float(os.environ.get("JAXGEAR_TEST_RSS_LIMIT_GB", "8")) * 2**30


def _rss() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


@pytest.fixture(scope="module", autouse=True)
def _bound_memory():
    """After each test module, clear JAX's caches when this process's RSS exceeds RSS_LIMIT."""
    yield
    if _rss() > RSS_LIMIT:
        import gc

        jax.clear_caches()
        gc.collect()


#: Casing mesh size of the coarse models, m (the built-in cases use 20 / 15 mm).
COARSE_MESH = 0.04


def coarse(case, mesh_size=COARSE_MESH):
    """`case` with its box casing meshed at `mesh_size` (m)."""
    return dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=mesh_size))


@pytest.fixture(scope="session")
def agb_coarse_case():
    """The AGB stage on linear bearings (`agb_linear`) with a 40 mm casing mesh (102 condensed
    DOF instead of the full case's)."""
    import jaxgear as jg

    return coarse(jg.cases.agb_linear())


@pytest.fixture(scope="session")
def agb_coarse(agb_coarse_case):
    """`(case, model)`: the built coarse AGB gearbox, built once per test process."""
    import jaxgear as jg

    return agb_coarse_case, jg.build(agb_coarse_case)


@pytest.fixture(scope="session")
def rig_coarse_case():
    """The centrifuge rig on linear bearings (`centrifuge_rig_linear`) with a 40 mm casing mesh."""
    import jaxgear as jg

    return coarse(jg.cases.centrifuge_rig_linear())


@pytest.fixture(scope="session")
def rig_coarse(rig_coarse_case):
    """`(case, model)`: the built coarse centrifuge-rig gearbox, built once per test process."""
    import jaxgear as jg

    return rig_coarse_case, jg.build(rig_coarse_case)
