"""Input checks and input types shared by the build-time casing modules (one-line ValueErrors).

Each check names the argument and the value it got, so that a bad casing input fails before
any meshing or assembly (docs/casing.md).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

__all__ = [
    "PathLike",
    "Real",
    "RealMatrix",
    "RealVector",
    "check_node_names",
    "material",
    "positive",
    "vector",
]

PathLike = str | os.PathLike
# Array-like inputs as users write them (tuples/lists of numbers, or NumPy arrays); spelled
# out because numpy.typing.ArrayLike's protocols do not runtime-check tuples of floats.
Real = float | int | np.floating | np.integer
RealVector = np.ndarray | Sequence[Real]
RealMatrix = np.ndarray | Sequence[np.ndarray | Sequence[Real]]


def positive(field: str, value: float) -> float:
    """`value` as a float; ValueError unless it is finite and > 0."""
    v = float(value)
    if not (np.isfinite(v) and v > 0.0):
        raise ValueError(f"{field}={value!r} must be a positive finite number")
    return v


def vector(field: str, value: RealVector, n: int) -> np.ndarray:
    """`value` as a float array of shape `(n,)`; ValueError unless it is `n` finite numbers."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field}={value!r} must be {n} numbers") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{field}={value!r} must be {n} finite numbers (got shape {a.shape})")
    return a


def material(E: float, nu: float, rho: float) -> tuple[float, float, float]:
    """`(E, nu, rho)` as floats: E > 0 (Pa), 0 < nu < 0.5, rho > 0 (kg/m³)."""
    E = positive("E", E)
    rho = positive("rho", rho)
    nu = float(nu)
    if not (0.0 < nu < 0.5):
        raise ValueError(f"nu={nu!r} must satisfy 0 < nu < 0.5")
    return E, nu, rho


def check_node_names(names: Sequence[str]) -> None:
    """ValueError unless every condensation-node name is a distinct non-empty string."""
    seen = set()
    for nm in names:
        if not isinstance(nm, str) or not nm:
            raise ValueError(f"node name {nm!r} must be a non-empty string")
        if nm in seen:
            raise ValueError(f"node name {nm!r} is used twice")
        seen.add(nm)
