"""Disk cache of condensed casings, and the ReducedSubstructure made from its arrays.

A condensed casing is stored as an ``.npz`` under :func:`default_cache_dir`, keyed by a
hash of every build input, the scikit-fem version and :data:`CODE_VERSION` (docs/casing.md).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import skfem

from ..substructure import ReducedSubstructure
from .checks import PathLike
from .coupling import Coupling
from .reduction import Condensed

__all__ = [
    "CODE_VERSION",
    "cache_path",
    "cached_substructure",
    "condensed_arrays",
    "default_cache_dir",
    "substructure_from_arrays",
]

#: Part of the cache key: bump whenever the mesher, the elements or the reduction change.
#: (The name is that of the module the casing code lived in when the key was introduced;
#: keeping it keeps existing caches valid, the numbers being unchanged.)
CODE_VERSION = "jaxgear.fe.casing/2"


def default_cache_dir() -> Path:
    """`$JAXGEAR_CACHE` if set, else `~/.cache/jaxgear`."""
    env = os.environ.get("JAXGEAR_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "jaxgear"


def _jsonable(x):
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in sorted(x.items(), key=lambda kv: str(kv[0]))}
    if isinstance(x, (str, bool, int)) or x is None:
        return x
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, (os.PathLike,)):
        return os.fspath(x)
    a = np.asarray(x)
    if a.dtype.kind in "fiub":
        return [repr(float(v)) for v in a.ravel()] + [list(a.shape)]
    return [_jsonable(v) for v in x]


def cache_path(cache_dir: PathLike | None, name: str, inputs: dict) -> Path:
    """The cache file of a casing called `name` built from `inputs` (any JSON-able tree)."""
    key = json.dumps(
        {"code": CODE_VERSION, "skfem": skfem.__version__, "inputs": _jsonable(inputs)},
        sort_keys=True,
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)[:40]
    base = default_cache_dir() if cache_dir is None else Path(cache_dir)
    return base / f"casing-{safe}-{digest}.npz"


def _save(path: Path, arrays: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)


def _load(path: Path) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError):
        return None


def substructure_from_arrays(arr: dict, name: str) -> ReducedSubstructure:
    """The :class:`ReducedSubstructure` of the arrays of :func:`condensed_arrays` (or a cache file)."""
    K, M, L = arr["K"], arr["M"], arr["L"]
    n = K.shape[0]
    return ReducedSubstructure(
        name=name,
        node_names=tuple(str(s) for s in arr["node_names"]),
        node_kinds=tuple(str(s) for s in arr["node_kinds"]),
        node_positions=jnp.asarray(arr["node_positions"], dtype=float),
        K=jnp.asarray(K, dtype=float),
        M_base=jnp.asarray(M, dtype=float),
        Mt=jnp.zeros((0, n, n)),
        Md=jnp.zeros((0, n, n)),
        Mp=jnp.zeros((0, n, n)),
        G_base=jnp.zeros((n, n)),
        Gp=jnp.zeros((0, n, n)),
        L_base=jnp.asarray(L, dtype=float),
        Lt=jnp.zeros((0, n, 6)),
        density_scale=jnp.asarray(1.0),
        disk_mass=jnp.zeros((0,)),
        disk_Id=jnp.zeros((0,)),
        disk_Ip=jnp.zeros((0,)),
        n_modes=int(arr["n_modes"]),
        grounded=bool(arr["grounded"]),
    )


def condensed_arrays(couplings: Sequence[Coupling], red: Condensed, n_modes: int) -> dict:
    """The arrays a condensed grounded casing is stored as (K, M, L, node data, modes)."""
    return {
        "K": red.K,
        "M": red.M,
        "L": red.L,
        "node_names": np.array([c.name for c in couplings]),
        "node_kinds": np.array([c.kind for c in couplings]),
        "node_positions": np.array([c.position for c in couplings]),
        "n_modes": np.array(n_modes),
        "grounded": np.array(True),
        "freqs_hz": red.freqs_hz,
    }


def cached_substructure(
    cache: bool, cache_dir: PathLike | None, name: str, inputs: dict, build: Callable[[], dict]
) -> ReducedSubstructure:
    """`build()`'s arrays as a substructure, read from / written to the cache if `cache`."""
    if not cache:
        return substructure_from_arrays(build(), name)
    path = cache_path(cache_dir, name, inputs)
    arr = _load(path) if path.exists() else None
    if arr is None:
        arr = build()
        _save(path, arr)
    return substructure_from_arrays(arr, name)
