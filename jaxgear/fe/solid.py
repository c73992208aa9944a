"""Solid 3D linear elasticity on a hexahedral or tetrahedral mesh (scikit-fem, build time).

Stiffness and consistent mass of isotropic linear elasticity, assembled by vectorised NumPy
element integrals on scikit-fem bases (docs/casing.md).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse
import skfem
from skfem.models.elasticity import lame_parameters

from .checks import material

__all__ = ["ELEMENTS", "SolidModel", "assemble_solid", "facet_points", "vertex_set_points"]


class SolidModel(NamedTuple):
    """Assembled 3D linear-elastic FE model (build-time NumPy/SciPy data, not a pytree).

    - `mesh`: the scikit-fem mesh; `basis`: the scalar scikit-fem basis of the element. Its
      DOFs are the FE *points* (vertices, and for quadratic elements edge mid-points, face
      and cell centres).
    - `points`: FE point coordinates, m, shape `(N, 3)`. Displacement DOF `3 p + c` is
      component `c` (x, y, z) of point `p` (node-major, like the condensed DOFs).
    - `K`: stiffness, N/m, `scipy.sparse` CSR, shape `(3N, 3N)`.
    - `M`: consistent mass, kg, same shape.
    """

    mesh: skfem.Mesh
    basis: skfem.CellBasis
    points: np.ndarray
    K: scipy.sparse.csr_matrix
    M: scipy.sparse.csr_matrix


# (element, Gauss integration order): 3×3×3 points for the 27-node hexahedron and 2×2×2 for
# the 8-node one (exact for stiffness and mass on parallelepipeds), degree 4 / 2 rules on
# tetrahedra (exact for P2 mass and stiffness / P1).
ELEMENTS = {
    (skfem.MeshHex1, True): (skfem.ElementHex2, 5),
    (skfem.MeshHex1, False): (skfem.ElementHex1, 3),
    (skfem.MeshTet1, True): (skfem.ElementTetP2, 4),
    (skfem.MeshTet1, False): (skfem.ElementTetP1, 2),
}

# elements per vectorised assembly chunk (bounds the (chunk, nq·6, 3·n_loc) work arrays)
_CHUNK = 256


def _assemble(basis: skfem.CellBasis, lam: float, mu: float, rho: float):
    """Vectorised element integration and sparse assembly of K and M.

    With $H_{aibj} = \\sum_q w_q\\, \\partial_i N_a\\, \\partial_j N_b$ (`basis.dx` holds
    $w_q |\\det J|$), the isotropic element stiffness is
    $K_{e,(ai)(bj)} = \\lambda H_{aibj} + \\mu H_{ajbi} + \\mu \\delta_{ij} \\sum_k H_{akbk}$
    and the consistent mass $M_{e,(ai)(bj)} = \\rho \\delta_{ij} \\sum_q w_q N_a N_b$; local DOF
    `3a + i` is component `i` of shape function `a` (as in the global numbering `3p + i`).
    """
    nloc = len(basis.basis)
    dx = basis.dx  # (e, q)
    nel, nq = dx.shape
    sdofs = basis.element_dofs  # (a, e)
    vdofs = (3 * sdofs.T[:, :, None] + np.arange(3)[None, None, :]).reshape(nel, 3 * nloc)
    n = 3 * basis.N
    m = 3 * nloc
    rr = np.repeat(np.arange(m), m)
    cc = np.tile(np.arange(m), m)
    rows = np.empty(nel * m * m, dtype=np.int64)
    cols = np.empty_like(rows)
    kv = np.empty(nel * m * m)
    mv = np.empty(nel * m * m)
    eye = np.eye(3)
    for s in range(0, nel, _CHUNK):
        e = slice(s, min(s + _CHUNK, nel))
        ne = e.stop - e.start
        g = np.stack([basis.basis[a][0].grad[:, e, :] for a in range(nloc)], axis=0)
        g = g.transpose(2, 3, 0, 1).reshape(ne, nq, m)  # (e, q, (a i))
        gw = g * dx[e][:, :, None]
        H = np.einsum("eqk,eql->ekl", gw, g, optimize=True).reshape(ne, nloc, 3, nloc, 3)
        tr = np.einsum("eakbk->eab", H)
        Ke = lam * H + mu * H.transpose(0, 1, 4, 3, 2)
        Ke += mu * tr[:, :, None, :, None] * eye[None, None, :, None, :]
        v = np.stack(
            [np.asarray(basis.basis[a][0])[e, :] for a in range(nloc)], axis=-1
        )  # (e, q, a)
        me = rho * np.einsum("eqa,eqb->eab", v * dx[e][:, :, None], v, optimize=True)
        Me = me[:, :, None, :, None] * eye[None, None, :, None, :]
        d = vdofs[e]
        sl = slice(s * m * m, e.stop * m * m)
        rows[sl] = d[:, rr].ravel()
        cols[sl] = d[:, cc].ravel()
        kv[sl] = Ke.ravel()
        mv[sl] = Me.ravel()
    K = scipy.sparse.csr_matrix((kv, (rows, cols)), shape=(n, n))
    M = scipy.sparse.csr_matrix((mv, (rows, cols)), shape=(n, n))
    K = 0.5 * (K + K.T)
    M = 0.5 * (M + M.T)
    return K.tocsr(), M.tocsr()


def assemble_solid(
    mesh: skfem.Mesh, *, E: float, nu: float, rho: float, quadratic: bool = True
) -> SolidModel:
    """Assemble isotropic linear elasticity and consistent mass on a 3D mesh (docs/casing.md).

    $$K = \\int_V \\varepsilon(v) : C : \\varepsilon(u)\\,dV,\\quad
    C\\varepsilon = 2\\mu\\varepsilon + \\lambda\\,\\mathrm{tr}(\\varepsilon) I,\\quad
    M = \\rho \\int_V v \\cdot u\\,dV$$

    with $\\lambda = E\\nu/((1+\\nu)(1-2\\nu))$, $\\mu = E/(2(1+\\nu))$. Elements: quadratic
    (``ElementHex2``, 27 nodes / ``ElementTetP2``, 10 nodes) or linear (``ElementHex1`` /
    ``ElementTetP1``) on straight-edged hexahedra / tetrahedra, with scikit-fem's shape
    functions and Gauss quadrature (3×3×3 points on the 27-node hexahedra, exact on
    parallelepipeds; degree-4 rule on P2 tetrahedra). The element integrals are vectorised
    in NumPy, which is one to two orders of magnitude faster than the generic ``skfem.asm``
    of the vector form and gives the same matrices (checked in the tests).

    **Arguments:**

    - `mesh`: ``skfem.MeshHex1`` or ``skfem.MeshTet1``, coordinates in m.
    - `E`: Young's modulus, Pa. `nu`: Poisson's ratio (0 < ν < 0.5). `rho`: density, kg/m³.
    - `quadratic`: quadratic (default) or linear elements.

    **Returns:** a :class:`SolidModel`.
    """
    E, nu, rho = material(E, nu, rho)
    key = (type(mesh), bool(quadratic))
    if key not in ELEMENTS:
        raise ValueError(
            f"mesh of type {type(mesh).__name__} is not supported: use a linear tetrahedral "
            "(MeshTet1) or hexahedral (MeshHex1) mesh"
        )
    elem, intorder = ELEMENTS[key]
    basis = skfem.Basis(mesh, elem(), intorder=intorder)
    lam, mu = lame_parameters(E, nu)
    K, M = _assemble(basis, lam, mu, rho)
    points = np.ascontiguousarray(basis.doflocs.T)
    return SolidModel(mesh, basis, points, K, M)


def facet_points(model: SolidModel, facets: np.ndarray) -> np.ndarray:
    """FE points (scalar DOFs) on the given facets: vertices, edge, face DOF points (sorted)."""
    return np.unique(model.basis.get_dofs(facets=np.asarray(facets)).all())


def vertex_set_points(model: SolidModel, vertices: np.ndarray) -> np.ndarray:
    """FE points of a vertex set: the vertices plus every edge/face DOF point whose edge/face
    has all its vertices in the set (so a quadratic element face in the set is fully in)."""
    mesh, sb = model.mesh, model.basis
    mask = np.zeros(mesh.nvertices, dtype=bool)
    mask[vertices] = True
    out = [sb.nodal_dofs[:, vertices].ravel()]
    if sb.edge_dofs.size:
        e = np.flatnonzero(np.all(mask[mesh.edges], axis=0))
        out.append(sb.edge_dofs[:, e].ravel())
    if sb.facet_dofs.size:
        f = np.flatnonzero(np.all(mask[mesh.facets], axis=0))
        out.append(sb.facet_dofs[:, f].ravel())
    return np.unique(np.concatenate(out))
