"""Readers of user casing data: solid meshes (meshio) and reduced matrices (Matrix Market).

Each failure is a one-line ValueError naming the file (docs/casing.md).
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np
import scipy.io
import scipy.sparse
import skfem
import skfem.io.meshio

__all__ = ["VOLUME_TYPES", "named_node_set", "read_matrix_market", "read_mesh", "volume_mesh"]


def read_mesh(path: Path) -> meshio.Mesh:
    """The mesh file at `path` (any format meshio reads)."""
    try:
        return meshio.read(path)
    # meshio raises many types (ReadError, KeyError, OSError, ...) and calls sys.exit when
    # no reader of a multi-reader extension (.msh) succeeds
    except (Exception, SystemExit) as err:  # noqa: BLE001
        raise ValueError(
            f"cannot read mesh file {os.fspath(path)!r}: {err or type(err).__name__}"
        ) from None


VOLUME_TYPES = {"tetra": skfem.MeshTet1, "hexahedron": skfem.MeshHex1}


def named_node_set(m: meshio.Mesh, set_name: str, path: Path) -> np.ndarray:
    """meshio point indices of a named set: point set, cell set, or gmsh physical group."""
    if set_name in m.point_sets:
        return np.unique(np.asarray(m.point_sets[set_name], dtype=np.int64))
    if set_name in m.cell_sets:
        idx = []
        for block, sel in zip(m.cells, m.cell_sets[set_name]):
            sel = np.asarray(sel, dtype=np.int64)
            if sel.size:
                idx.append(block.data[sel].ravel())
        if idx:
            return np.unique(np.concatenate(idx))
    if set_name in m.field_data and "gmsh:physical" in m.cell_data:
        tag = int(np.asarray(m.field_data[set_name]).ravel()[0])
        idx = [
            block.data[np.asarray(tags) == tag].ravel()
            for block, tags in zip(m.cells, m.cell_data["gmsh:physical"])
        ]
        idx = [i for i in idx if i.size]
        if idx:
            return np.unique(np.concatenate(idx))
    known = sorted(set(m.point_sets) | set(m.cell_sets) | set(m.field_data))
    raise ValueError(
        f"mesh file {os.fspath(path)!r} has no node set {set_name!r} (looked in point sets, "
        f"cell sets and gmsh physical names; found {known})"
    )


def read_matrix_market(path: Path, what: str) -> np.ndarray:
    """A real, square, finite, symmetric (rtol 1e-8) matrix from a Matrix Market file.

    **Arguments:** `path`; `what`: the matrix's name in messages (``"K"``).
    **Returns:** the symmetrised dense matrix.
    """
    try:
        A = scipy.io.mmread(path)
    except Exception as err:  # noqa: BLE001 - mmread raises OSError, ValueError, IndexError...
        raise ValueError(
            f"cannot read {what} Matrix Market file {os.fspath(path)!r}: {err}"
        ) from None
    A = A.toarray() if scipy.sparse.issparse(A) else np.asarray(A)
    if A.dtype.kind not in "fiu":
        raise ValueError(f"{what} file {os.fspath(path)!r}: entries must be real, got {A.dtype}")
    A = A.astype(float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{what} file {os.fspath(path)!r}: matrix is not square, shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{what} file {os.fspath(path)!r}: matrix has non-finite entries")
    scale = np.max(np.abs(A)) if A.size else 0.0
    asym = np.max(np.abs(A - A.T)) if A.size else 0.0
    if asym > 1e-8 * scale:
        raise ValueError(
            f"{what} file {os.fspath(path)!r}: matrix is not symmetric "
            f"(max |A - Aᵀ| = {asym:.3g} > 1e-8 · max |A| = {1e-8 * scale:.3g})"
        )
    return 0.5 * (A + A.T)


def volume_mesh(m: meshio.Mesh, path: Path, scale: float) -> tuple[skfem.Mesh, np.ndarray]:
    """The volume cells of `m` as a scikit-fem mesh, coordinates times `scale` (to m).

    The volume cells must be all ``tetra`` or all ``hexahedron`` (linear geometry); points
    that no volume cell uses are dropped.

    **Returns:** `(mesh, remap)`: ``skfem.MeshTet1`` or ``skfem.MeshHex1``, and the vertex
    index in it of each meshio point (-1 for a dropped one).
    """
    types = [c.type for c in m.cells if c.type in VOLUME_TYPES or c.dim == 3]
    types = sorted(set(types))
    if len(types) != 1 or types[0] not in VOLUME_TYPES:
        raise ValueError(
            f"mesh file {os.fspath(path)!r}: volume cells must be all 'tetra' or all "
            f"'hexahedron' (linear), found {types or 'none'}"
        )
    ctype = types[0]
    cells = np.concatenate([c.data for c in m.cells if c.type == ctype])
    used, inv = np.unique(cells, return_inverse=True)
    remap = -np.ones(m.points.shape[0], dtype=np.int64)
    remap[used] = np.arange(used.size)
    pts = np.asarray(m.points, dtype=float)[used, :3] * scale
    vm = meshio.Mesh(pts, [(ctype, inv.reshape(cells.shape))])
    try:
        mesh = skfem.io.meshio.from_meshio(vm)
    except Exception as err:  # noqa: BLE001 - scikit-fem's mesh checks raise various types
        raise ValueError(f"mesh file {os.fspath(path)!r} is not a valid mesh: {err}") from None
    return mesh, remap

