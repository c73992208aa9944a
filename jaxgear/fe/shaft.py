"""Stepped shafts with rigid disks: Timoshenko beam FE model and its condensation (docs/shafts.md).

Build-time code (NumPy/SciPy). A shaft is a sequence of cylindrical segments laid end to end
along its axis, from axial coordinate 0. `shaft_fe` meshes it with the Timoshenko elements of
`jaxgear.fe.beam`; `condense_shaft` reduces it (Guyan, or Craig–Bampton) to named
condensation nodes that are beam nodes, with the gear bodies and other disks as rigid bodies,
and returns a `jaxgear.substructure.ReducedSubstructure`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np
import scipy.sparse

from ..substructure import NODE_KINDS, ReducedSubstructure
from .beam import ArrayIn, Real, element_matrices, shear_coefficient
from .condense import craig_bampton, guyan, reduce_matrices, rigid_body_vectors

__all__ = ["ShaftFE", "condense_shaft", "shaft_fe"]

#: Two axial positions closer than this (m) are the same node.
Z_TOL = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class ShaftFE:
    """Full (unreduced) Timoshenko-beam model of a stepped shaft (docs/shafts.md#timoshenko-beam-element).

    DOFs are node-major, 6 per node, ``ux uy uz θx θy θz`` (DOF ``6*i + j``), in the shaft's
    own frame: axis along +z, axial coordinate `z` from the shaft's start. The model is free
    (no supports): `K` has six rigid-body modes.

    **Fields:**

    - `segments`: the validated `(length, d_outer, d_inner)` triples, m.
    - `E`, `nu`, `rho`: Young's modulus (Pa), Poisson's ratio, density (kg/m³).
    - `z`: node axial positions, m, shape `(n_nodes,)`, increasing.
    - `element_segment`: segment index of each element, shape `(n_nodes - 1,)`.
    - `kappa`: shear coefficient of each element (Cowper), shape `(n_nodes - 1,)`.
    - `K`: stiffness, `scipy.sparse.csr_array` of shape `(6 n_nodes, 6 n_nodes)`.
    - `M`: consistent material mass (translational + rotary inertia), same shape, kg.
    - `G`: material gyroscopic matrix per unit spin (rad/s) about +z, skew-symmetric, kg·m².
    """

    segments: tuple[tuple[float, float, float], ...]
    E: float
    nu: float
    rho: float
    z: np.ndarray
    element_segment: np.ndarray
    kappa: np.ndarray
    K: scipy.sparse.csr_array
    M: scipy.sparse.csr_array
    G: scipy.sparse.csr_array

    @property
    def n_nodes(self) -> int:
        return int(self.z.size)

    @property
    def n_elements(self) -> int:
        return int(self.z.size) - 1

    @property
    def n_dof(self) -> int:
        return 6 * int(self.z.size)

    @property
    def length(self) -> float:
        """Total shaft length, m."""
        return float(self.z[-1])

    def node_index(self, z: Real, *, what: str = "z") -> int:
        """Index of the FE node at axial position `z` (m); ValueError if there is none."""
        i = int(np.argmin(np.abs(self.z - z)))
        if not abs(self.z[i] - z) <= Z_TOL:
            raise ValueError(
                f"{what}={z!r} m is not an FE node of the shaft (nearest node at "
                f"z={self.z[i]!r} m; shaft spans 0..{self.length!r} m); add it to required_z"
            )
        return i


def _as_float(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}={value!r} must be a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}={value!r} must be finite")
    return v


def _validate_segments(segments) -> tuple[tuple[float, float, float], ...]:
    segs = list(segments)
    if not segs:
        raise ValueError("segments is empty: a shaft needs at least one segment")
    out = []
    for i, seg in enumerate(segs):
        try:
            length, d_outer, d_inner = seg
        except (TypeError, ValueError):
            raise ValueError(
                f"shaft segment {i}: {seg!r} must be a (length, d_outer, d_inner) triple in m"
            ) from None
        length = _as_float(length, f"shaft segment {i}: length")
        d_outer = _as_float(d_outer, f"shaft segment {i}: d_outer")
        d_inner = _as_float(d_inner, f"shaft segment {i}: d_inner")
        if length <= 0:
            raise ValueError(f"shaft segment {i}: length={length!r} m must be positive")
        if d_outer <= 0:
            raise ValueError(f"shaft segment {i}: d_outer={d_outer!r} m must be positive")
        if d_inner < 0:
            raise ValueError(f"shaft segment {i}: d_inner={d_inner!r} m must be non-negative")
        if d_inner >= d_outer:
            raise ValueError(
                f"shaft segment {i}: d_inner={d_inner!r} m must be smaller than "
                f"d_outer={d_outer!r} m"
            )
        out.append((length, d_outer, d_inner))
    return tuple(out)


def shaft_fe(
    segments: Sequence[Sequence[Real]],
    E: Real,
    nu: Real,
    rho: Real,
    required_z: ArrayIn = (),
    max_element_length: Real = 0.01,
) -> ShaftFE:
    """Mesh a stepped, possibly hollow shaft with 3D Timoshenko beam elements (docs/shafts.md#timoshenko-beam-element).

    Segment `k` spans $[\\sum_{j<k} L_j, \\sum_{j\\le k} L_j]$. Nodes are placed at every
    segment boundary and every `required_z` (positions closer than `Z_TOL` merge); each
    interval between these is split evenly into the fewest elements no longer than
    `max_element_length`. Element matrices come from `jaxgear.fe.beam` (Cowper shear
    coefficient per segment) and are assembled into sparse global matrices.

    **Arguments:**

    - `segments`: `(length, d_outer, d_inner)` per segment, m; length > 0, d_outer > 0,
      0 ≤ d_inner < d_outer.
    - `E`: Young's modulus, Pa (> 0).
    - `nu`: Poisson's ratio, in (-1, 0.5).
    - `rho`: density, kg/m³ (> 0).
    - `required_z`: axial positions (m, within the shaft) that must be nodes: condensation
      nodes, disks.
    - `max_element_length`: largest element length, m (> 0).

    **Returns:**

    A `ShaftFE`.
    """
    segs = _validate_segments(segments)
    E = _as_float(E, "E")
    nu = _as_float(nu, "nu")
    rho = _as_float(rho, "rho")
    h = _as_float(max_element_length, "max_element_length")
    if E <= 0:
        raise ValueError(f"E={E!r} Pa must be positive")
    if not -1.0 < nu < 0.5:
        raise ValueError(f"nu={nu!r} (Poisson's ratio) must lie in (-1, 0.5)")
    if rho <= 0:
        raise ValueError(f"rho={rho!r} kg/m^3 must be positive")
    if h <= 0:
        raise ValueError(f"max_element_length={h!r} m must be positive")

    bounds = np.concatenate([[0.0], np.cumsum([s[0] for s in segs])])
    total = float(bounds[-1])
    req = []
    for k, zr in enumerate(np.ravel(np.asarray(required_z, dtype=object))):
        zr = _as_float(zr, f"required_z[{k}]")
        if zr < -Z_TOL or zr > total + Z_TOL:
            raise ValueError(
                f"required_z[{k}]={zr!r} m is outside the shaft, which spans 0..{total!r} m"
            )
        req.append(min(max(zr, 0.0), total))
    # Breakpoints: segment boundaries take precedence over nearby required positions.
    pts = list(bounds)
    for zr in sorted(req):
        if np.min(np.abs(np.asarray(pts) - zr)) > Z_TOL:
            pts.append(zr)
    pts = np.sort(np.asarray(pts))

    z_nodes = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n_sub = max(1, math.ceil((b - a) / h - 1e-9))
        z_nodes.append(np.linspace(a, b, n_sub + 1)[1:])
    z = np.concatenate(z_nodes)
    z[-1] = total

    L_el = np.diff(z)
    mid = 0.5 * (z[:-1] + z[1:])
    seg_idx = np.clip(np.searchsorted(bounds, mid) - 1, 0, len(segs) - 1)
    d_o = np.array([segs[k][1] for k in seg_idx])
    d_i = np.array([segs[k][2] for k in seg_idx])
    kappa_seg = np.array([shear_coefficient(nu, s[1], s[2]) for s in segs])
    kappa = kappa_seg[seg_idx]
    Ke, Me, Ge = element_matrices(L_el, E, nu, rho, d_o, d_i, kappa)

    ne, n = L_el.size, 6 * z.size
    dofs = 6 * np.arange(ne)[:, None] + np.arange(12)[None, :]
    rows = np.broadcast_to(dofs[:, :, None], (ne, 12, 12)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (ne, 12, 12)).ravel()

    def assemble(Ae):
        return scipy.sparse.csr_array(
            scipy.sparse.coo_array((Ae.ravel(), (rows, cols)), shape=(n, n))
        )

    return ShaftFE(
        segments=segs,
        E=E,
        nu=nu,
        rho=rho,
        z=z,
        element_segment=seg_idx,
        kappa=kappa,
        K=assemble(Ke),
        M=assemble(Me),
        G=assemble(Ge),
    )


def _validate_nodes(fe: ShaftFE, nodes) -> tuple[list[str], list[str], np.ndarray]:
    names, kinds, idx = [], [], []
    nodes = list(nodes)
    if not nodes:
        raise ValueError("nodes is empty: a condensed shaft needs at least one condensation node")
    for k, entry in enumerate(nodes):
        try:
            node_name, kind, zk = entry
        except (TypeError, ValueError):
            raise ValueError(
                f"nodes[{k}]: {entry!r} must be a (node_name, kind, z) triple"
            ) from None
        if not isinstance(node_name, str) or not node_name:
            raise ValueError(f"nodes[{k}]: node_name={node_name!r} must be a non-empty string")
        if node_name in names:
            raise ValueError(f"nodes[{k}]: node_name={node_name!r} is used twice")
        if kind not in NODE_KINDS:
            raise ValueError(
                f"nodes[{k}] {node_name!r}: unknown kind={kind!r}; expected one of {NODE_KINDS}"
            )
        zk = _as_float(zk, f"nodes[{k}] {node_name!r}: z")
        i = fe.node_index(zk, what=f"nodes[{k}] {node_name!r}: z")
        if i in idx:
            other = names[idx.index(i)]
            raise ValueError(
                f"nodes[{k}] {node_name!r}: z={zk!r} m is the same FE node as node {other!r}"
            )
        names.append(node_name)
        kinds.append(kind)
        idx.append(i)
    return names, kinds, np.asarray(idx, dtype=np.int64)


def _validate_disks(fe: ShaftFE, disks):
    names, idx, props = [], [], []
    for k, entry in enumerate(disks):
        try:
            disk_name, zk, mass, Id, Ip = entry
        except (TypeError, ValueError):
            raise ValueError(
                f"disks[{k}]: {entry!r} must be a (disk_name, z, mass, Id, Ip) tuple"
            ) from None
        if not isinstance(disk_name, str) or not disk_name:
            raise ValueError(f"disks[{k}]: disk_name={disk_name!r} must be a non-empty string")
        if disk_name in names:
            raise ValueError(f"disks[{k}]: disk_name={disk_name!r} is used twice")
        zk = _as_float(zk, f"disk {disk_name!r}: z")
        vals = []
        for field, v, unit in (("mass", mass, "kg"), ("Id", Id, "kg*m^2"), ("Ip", Ip, "kg*m^2")):
            v = _as_float(v, f"disk {disk_name!r}: {field}")
            if v < 0:
                raise ValueError(f"disk {disk_name!r}: {field}={v!r} {unit} must be non-negative")
            vals.append(v)
        idx.append(fe.node_index(zk, what=f"disk {disk_name!r}: z"))
        names.append(disk_name)
        props.append(vals)
    props = np.asarray(props, dtype=float).reshape(-1, 3)
    return names, np.asarray(idx, dtype=np.int64), props


def condense_shaft(
    fe: ShaftFE,
    nodes: Sequence[Sequence[Any]],
    disks: Sequence[Sequence[Any]] = (),
    *,
    name: str,
    origin: ArrayIn = (0.0, 0.0, 0.0),
    n_modes: int = 0,
) -> ReducedSubstructure:
    """Condense a shaft FE model with rigid disks to its condensation nodes (docs/shafts.md#guyan-condensation).

    With the condensation-node DOFs as masters, $T$ is the Guyan basis
    $[I;\\,-K_{ss}^{-1}K_{sm}]$ (`n_modes = 0`) or the Craig–Bampton basis with `n_modes`
    fixed-interface modes appended (computed with the nominal mass, material plus disks, and
    mass-normalised to it). Every matrix is condensed with the same $T$:

    $$K^* = T^\\mathsf{T} K T,\\quad M_\\text{base} = T^\\mathsf{T} M T,\\quad
    G_\\text{base} = T^\\mathsf{T} G T,\\quad L_\\text{base} = T^\\mathsf{T} M R,$$

    and per disk $d$ at FE node $j$ (master or slave), with $T_j$ the 6 rows of node $j$:
    $M_{t,d} = T_{j,u}^\\mathsf{T} T_{j,u}$ (translations),
    $M_{d,d} = T_{j,\\theta_x}^\\mathsf{T}T_{j,\\theta_x} + T_{j,\\theta_y}^\\mathsf{T}T_{j,\\theta_y}$,
    $M_{p,d} = T_{j,\\theta_z}^\\mathsf{T}T_{j,\\theta_z}$,
    $G_{p,d} = T_{j,\\theta_x}^\\mathsf{T}T_{j,\\theta_y} - T_{j,\\theta_y}^\\mathsf{T}T_{j,\\theta_x}$,
    $L_{t,d} = T_{j,u}^\\mathsf{T} R_{j,u}$. $R$ holds the full model's rigid-body vectors about
    the body origin (`rigid_body_vectors`). Because $K R = 0$, the Guyan (and Craig–Bampton)
    basis contains the rigid motions, so $L = M^* R^*$ exactly for the free shaft, where $R^*$
    are the rigid-body vectors of the condensation nodes (zero in modal rows); disk rotary
    inertias contribute to $M^* R^*$ through `Md`, `Mp` but have no slot in
    `ReducedSubstructure.L` (which carries only `Lt` per unit disk mass).

    The shaft axis is the body-frame line through `(origin[0], origin[1])` along +z; the FE
    axial coordinate is measured from `origin[2]`. Shaft DOFs are body-frame DOFs (no
    rotation of axes).

    **Arguments:**

    - `fe`: the shaft model from `shaft_fe`.
    - `nodes`: `(node_name, kind, z)` per condensation node, kinds from
      `jaxgear.substructure.NODE_KINDS`, `z` (m) an FE node (use `required_z`); the node
      order fixes the DOF order (node `i` owns DOFs `6i..6i+5`).
    - `disks`: `(disk_name, z, mass, Id, Ip)` per rigid disk: z (m) at an FE node, mass (kg),
      diametral and polar moments of inertia about the disk's centre (kg·m²), all ≥ 0.
    - `name`: label of the substructure.
    - `origin`: body-frame position of the shaft's axial coordinate 0, m, shape `(3,)`.
    - `n_modes`: number of Craig–Bampton fixed-interface modes (0 = Guyan).

    **Returns:**

    A `ReducedSubstructure` with `density_scale = 1`, `grounded = False`, float64 JAX arrays.
    """
    if not isinstance(name, str):
        raise ValueError(f"name={name!r} must be a string")
    o = np.asarray(origin, dtype=float)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise ValueError(f"origin={origin!r} must be three finite coordinates in m")
    if int(n_modes) != n_modes or n_modes < 0:
        raise ValueError(f"n_modes={n_modes!r} must be a non-negative integer")
    n_modes = int(n_modes)
    node_names, node_kinds, idx = _validate_nodes(fe, nodes)
    disk_names, didx, dprops = _validate_disks(fe, disks)

    masters = (6 * idx[:, None] + np.arange(6)[None, :]).ravel()
    if n_modes > fe.n_dof - masters.size:
        raise ValueError(
            f"n_modes={n_modes} exceeds the {fe.n_dof - masters.size} internal DOFs of the shaft"
        )
    if n_modes == 0:
        T = guyan(fe.K, masters)
    else:
        diag = np.zeros(fe.n_dof)
        for j, (m, Id, Ip) in zip(didx, dprops):
            diag[6 * j : 6 * j + 3] += m
            diag[6 * j + 3 : 6 * j + 5] += Id
            diag[6 * j + 5] += Ip
        M_nom = fe.M + scipy.sparse.diags_array(diag, format="csr")
        T, _ = craig_bampton(fe.K, M_nom, masters, n_modes=n_modes)

    K_r, M_r, G_r = reduce_matrices(T, fe.K, fe.M, fe.G)
    pos = np.column_stack([np.full(fe.n_nodes, o[0]), np.full(fe.n_nodes, o[1]), o[2] + fe.z])
    R = rigid_body_vectors(pos)
    L_r = T.T @ (fe.M @ R)

    n = T.shape[1]
    nd = len(disk_names)
    Mt, Md, Mp, Gp = (np.zeros((nd, n, n)) for _ in range(4))
    Lt = np.zeros((nd, n, 6))
    for d, j in enumerate(didx):
        Tj = T[6 * j : 6 * j + 6]
        Mt[d] = Tj[0:3].T @ Tj[0:3]
        Md[d] = np.outer(Tj[3], Tj[3]) + np.outer(Tj[4], Tj[4])
        Mp[d] = np.outer(Tj[5], Tj[5])
        Gp[d] = np.outer(Tj[3], Tj[4]) - np.outer(Tj[4], Tj[3])
        Lt[d] = Tj[0:3].T @ R[6 * j : 6 * j + 3]

    f64 = lambda a: jnp.asarray(a, dtype=jnp.float64)
    return ReducedSubstructure(
        name=name,
        node_names=tuple(node_names),
        node_kinds=tuple(node_kinds),
        node_positions=f64(pos[idx]),
        K=f64(K_r),
        M_base=f64(M_r),
        Mt=f64(Mt),
        Md=f64(Md),
        Mp=f64(Mp),
        G_base=f64(G_r),
        Gp=f64(Gp),
        L_base=f64(L_r),
        Lt=f64(Lt),
        density_scale=f64(1.0),
        disk_mass=f64(dprops[:, 0]),
        disk_Id=f64(dprops[:, 1]),
        disk_Ip=f64(dprops[:, 2]),
        n_modes=n_modes,
        grounded=False,
    )
