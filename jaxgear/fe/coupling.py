"""Condensation nodes of a solid: RBE3 (distributing) couplings to surfaces and point sets.

A condensation node is coupled to FE points with non-negative weights summing to one; its
translation is the weighted mean of their displacements and its rotation their weighted
least-squares rigid fit (docs/casing.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.sparse
import skfem

from .checks import RealVector, vector
from .condense import rbe3_coupling
from .solid import SolidModel, facet_points

__all__ = [
    "Coupling",
    "coupling_matrix",
    "measurement_facets",
    "point_coupling",
    "surface_coupling",
]


class Coupling(NamedTuple):
    """A condensation node and the FE points it is coupled to (docs/casing.md).

    - `name`, `kind`: node label and kind (``jaxgear.substructure.NODE_KINDS``).
    - `position`: condensation-node position, m, shape `(3,)`.
    - `points`: coupled FE point indices, shape `(k,)`.
    - `weights`: RBE3 weights, shape `(k,)`, non-negative, summing to one.
    """

    name: str
    kind: str
    position: np.ndarray
    points: np.ndarray
    weights: np.ndarray


def surface_coupling(
    model: SolidModel,
    facets: RealVector,
    position: RealVector,
    *,
    name: str,
    kind: str,
) -> Coupling:
    """RBE3 coupling of a condensation node to a surface, with consistent area weights.

    The weights are the surface integrals of the FE shape functions over the facets,
    $w_i = \\int_S N_i\\,dA / A$, so that the node's translation is the area mean
    $\\frac{1}{A}\\int_S u\\,dA$ of the surface displacement (for the quadratic elements the
    face weights are positive, 1:4:16 Simpson-like on a hexahedron face; on a P2 triangle the
    vertices integrate to zero and only the edge points carry weight). Its rotation is the
    weighted least-squares rigid fit (:func:`jaxgear.fe.condense.rbe3_coupling`).

    **Arguments:**

    - `model`: the assembled :class:`jaxgear.fe.solid.SolidModel`.
    - `facets`: boundary-facet indices of `model.mesh`, shape `(n_f,)`.
    - `position`: condensation-node position, m, shape `(3,)`.
    - `name`, `kind`: node label and kind.

    **Returns:** a :class:`Coupling`.
    """
    facets = np.asarray(facets, dtype=np.int64)
    if facets.size == 0:
        raise ValueError(f"condensation node {name!r}: no facets to couple to")
    fb = skfem.FacetBasis(model.mesh, model.basis.elem, facets=facets)
    b = skfem.asm(skfem.LinearForm(lambda v, w: v), fb)
    pts = facet_points(model, facets)
    w = b[pts]
    w = np.where(np.abs(w) <= 1e-12 * np.abs(w).max(), 0.0, w)
    if np.any(w < 0):  # pragma: no cover - not for the supported elements
        raise ValueError(f"condensation node {name!r}: negative surface weights")
    return Coupling(name, kind, vector("position", position, 3), pts, w / w.sum())


def point_coupling(
    model: SolidModel, pts: np.ndarray, position: RealVector, *, name: str, kind: str
) -> Coupling:
    """RBE3 coupling of a condensation node to FE points `pts` with equal weights.

    **Arguments:** `model`; `pts`: FE point indices; `position`: node position, m, `(3,)`;
    `name`, `kind`: node label and kind. **Returns:** a :class:`Coupling`.
    """
    pts = np.unique(np.asarray(pts, dtype=np.int64))
    return Coupling(
        name, kind, vector("position", position, 3), pts, np.full(pts.size, 1.0 / pts.size)
    )


def measurement_facets(mesh: skfem.Mesh, point: np.ndarray, radius: float, h: float) -> np.ndarray:
    """The boundary facets of a measurement patch around `point` (m).

    The facets whose centroids lie within `radius` (m) of `point`, or the nearest one if
    none does (ValueError if that is farther than `radius + h`, `h` the element size, m),
    closed by every boundary facet whose vertices all belong to them.

    **Returns:** boundary-facet indices of `mesh`.
    """
    bf = mesh.boundary_facets()
    cen = mesh.p[:, mesh.facets[:, bf]].mean(axis=1).T
    d = np.linalg.norm(cen - point, axis=1)
    sel = bf[d <= radius]
    if sel.size == 0:
        j = int(np.argmin(d))
        if d[j] > radius + h:
            raise ValueError(
                f"measurement_point={point.tolist()!r} m is {float(d[j])!r} m from the nearest casing "
                f"surface facet; put it on the casing surface (within measurement_radius="
                f"{float(radius)!r} m)"
            )
        sel = bf[j : j + 1]
    # close the patch: every boundary facet whose vertices all belong to it (so that the same
    # coupling results from the patch's node set, as in casing_from_mesh)
    mask = np.zeros(mesh.nvertices, dtype=bool)
    mask[mesh.facets[:, sel].ravel()] = True
    return bf[np.all(mask[mesh.facets[:, bf]], axis=0)]


def coupling_matrix(model: SolidModel, couplings: Sequence[Coupling]) -> scipy.sparse.csr_matrix:
    """The stacked RBE3 coupling matrix `W` (`q = W u`), shape `(6 n_c, 3N)`, CSR."""
    rows, cols, vals = [], [], []
    for i, c in enumerate(couplings):
        keep = c.weights > 0
        pts = c.points[keep]
        try:
            Wc = rbe3_coupling(c.position, model.points[pts], c.weights[keep])
        except ValueError as err:
            raise ValueError(f"condensation node {c.name!r}: {err}") from None
        dof = (3 * pts[:, None] + np.arange(3)[None, :]).ravel()
        r, k = np.nonzero(Wc)
        rows.append(6 * i + r)
        cols.append(dof[k])
        vals.append(Wc[r, k])
    n = 3 * model.points.shape[0]
    return scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(6 * len(couplings), n),
    )
