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
#: (`JAXGEAR_TEST_RSS_LIMIT_GB`, default 8). Set high: each clearing costs the recompilation of
#: the fixtures' functions (at 3 GB, checked per module, it made the fast tier 1.7x slower).
RSS_LIMIT = float(os.environ.get("JAXGEAR_TEST_RSS_LIMIT_GB", "8")) * 2**30


def _max_map_count() -> int:
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read())
    except (OSError, ValueError):
        return 65530


#: Number of memory mappings above which a test process drops JAX's compiled executables
#: (`JAXGEAR_TEST_MAP_LIMIT`; default 30,000, at most 45 % of the kernel's `vm.max_map_count`,
#: 65,530 by default). Compiled CPU programs hold memory mappings of JIT code until they are
#: freed (a few per program), and a slow-tier worker grew past 35,000 at 4.6 GB RSS, far below
#: RSS_LIMIT. At the kernel's limit every new `mmap` fails: Python raises MemoryError with free
#: RAM, XLA reports "Failed to materialize symbols" or aborts the process. Reproduced with
#: `vm.max_map_count` lowered to 12,000: the fast tier in one process aborted inside XLA
#: compilation at ~11,500 mappings without this guard, and passed with it.
MAP_LIMIT = int(os.environ.get("JAXGEAR_TEST_MAP_LIMIT", min(30_000, _max_map_count() * 45 // 100)))


def _rss() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _map_count() -> int:
    try:
        with open("/proc/self/maps", "rb") as f:
            return f.read().count(b"\n")
    except OSError:
        return 0


def _trim_heap() -> None:
    """Hand the C heap's free pages back to the system (glibc's `malloc_trim`): after
    `jax.clear_caches` the freed executables otherwise stay in this process's RSS."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


@pytest.fixture(autouse=True)
def _bound_memory():
    """After each test, clear JAX's caches when this process holds more than MAP_LIMIT memory
    mappings or more than RSS_LIMIT resident memory (the next test recompiles what it needs)."""
    yield
    if _map_count() > MAP_LIMIT or _rss() > RSS_LIMIT:
        import gc

        jax.clear_caches()
        gc.collect()
        _trim_heap()


@pytest.fixture(scope="session", autouse=True)
def _no_persistent_compilation_cache():
    """Keep JAX's persistent compilation cache off in test processes.

    The `jaxgear` command switches it on at its entry point (a global JAX setting), and many
    tests call the command in-process: from then on every compilation of that worker would be
    serialised to disk, so later tests would run differently depending on which tests the
    worker ran before (in CI a failed cache write became a warning, which the suite turns into
    an error).
    """
    import jaxgear.io

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(jaxgear.io, "enable_compilation_cache", lambda path=None: None)
        yield
    assert jax.config.jax_compilation_cache_dir is None, (
        "a test switched on JAX's persistent compilation cache: "
        f"{jax.config.jax_compilation_cache_dir}")


@pytest.fixture(autouse=True)
def _restore_eqx_on_error():
    """Undo the `jaxgear` command's `EQX_ON_ERROR=nan` after each test: set by an in-process
    call, it would otherwise reach every subprocess the worker starts later (benchmarks,
    notebook kernels, two-process studies) and turn their raising checks into NaN."""
    before = os.environ.get("EQX_ON_ERROR")
    yield
    if before is None:
        os.environ.pop("EQX_ON_ERROR", None)
    else:
        os.environ["EQX_ON_ERROR"] = before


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
