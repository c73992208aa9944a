r"""Differentiable (JAX) build of a stepped shaft and its Guyan condensation (docs/shafts.md#differentiable-geometry).

The same model as the build-time NumPy code (`jaxgear.fe.beam`, `jaxgear.fe.shaft`): 3D
Timoshenko beam elements with Cowper's shear coefficient, consistent mass and the gyroscopic
matrix, rigid disks, Guyan condensation to the condensation nodes. Here every geometric
quantity is a JAX array, so the condensed matrices are differentiable with respect to the
segment lengths, outer and inner diameters and the axial positions of the condensation nodes
and disks.

**Static shapes.** The mesh *topology* is fixed by the nominal shaft (:func:`shaft_layout`):
the ordered list of breakpoints (segment boundaries and the positions of nodes and disks, the
coincident ones merged as the NumPy mesher merges them) and the number of elements between
each pair of consecutive breakpoints. Geometry enters only through the element lengths: the
interval between two breakpoints is split evenly into its fixed number of elements, so moving
a bearing lengthens the elements on one side and shortens those on the other. At the nominal
geometry the mesh is the NumPy mesh node for node, and the condensed matrices agree with
`jaxgear.fe.shaft.condense_shaft` to round-off (tested to 1e-10).

**Positions.** A breakpoint is either a segment boundary (its position is the sum of the
segment lengths before it) or a *position group*: a condensation node and the disks at the
same axial position (the gear node and the gear body), or disks alone. A group has one axial
coordinate, measured from the shaft start (as in the case file): changing a segment length
moves the later segment boundaries (and the shaft end) but not the groups. A node or disk
that coincides with a segment boundary moves with that boundary. A geometry is *valid* while
every length and diameter is positive, every bore is smaller than its outer diameter, and the
breakpoints keep their nominal order (no bearing moved past a shoulder, the shaft end or
another node): :func:`geometry_problems` names what is wrong.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ..substructure import ReducedSubstructure, rigid_body_vectors
from .beam import cowper_kappa, element_matrices_xp
from .shaft import Z_TOL

__all__ = [
    "ShaftGeometry",
    "ShaftLayout",
    "element_matrices",
    "geometry_problems",
    "geometry_valid",
    "shaft_layout",
    "shaft_recovery",
    "shaft_substructure",
]

def shear_coefficient(nu, d_outer, d_inner):
    """Cowper's shear coefficient of a hollow circle (`jaxgear.fe.beam.shear_coefficient`,
    the same formula without the concrete-value checks), traceable."""
    return cowper_kappa(nu, d_outer, d_inner)


def element_matrices(
    L: Float[Array, " ne"], E: float, nu: float, rho: float,
    d_outer: Float[Array, " ne"], d_inner: Float[Array, " ne"], kappa: Float[Array, " ne"],
) -> tuple[Float[Array, "ne 12 12"], Float[Array, "ne 12 12"], Float[Array, "ne 12 12"]]:
    """Timoshenko element stiffness, consistent mass and gyroscopic matrices, in JAX.

    `jaxgear.fe.beam.element_matrices_xp` with `jax.numpy`: the one implementation of the
    formulas of `timoshenko_beam` and `beam_gyroscopic` (docs/shafts.md#timoshenko-beam-element),
    vectorised over `ne` elements.

    **Arguments:**

    - `L`: element lengths, m, shape `(ne,)`.
    - `E`, `nu`, `rho`: Young's modulus (Pa), Poisson's ratio, density (kg/m³).
    - `d_outer`, `d_inner`, `kappa`: section diameters (m) and shear coefficient per element.

    **Returns:** `(K, M, G)`, each `(ne, 12, 12)`: N/m…, kg…, kg·m² per rad/s of spin.
    """
    return element_matrices_xp(jnp, L, E, nu, rho, d_outer, d_inner, kappa)


class ShaftGeometry(eqx.Module):
    """The differentiable geometry of one shaft (SI, m).

    **Fields:**

    - `length`, `d_outer`, `d_inner`: per segment, in the case's order, shape `(n_seg,)`.
    - `z`: axial position of each position group of the layout (`ShaftLayout.groups`), from
      the shaft start, shape `(n_groups,)`.
    """

    length: Float[Array, " s"]
    d_outer: Float[Array, " s"]
    d_inner: Float[Array, " s"]
    z: Float[Array, " g"]


@dataclasses.dataclass(frozen=True)
class ShaftLayout:
    """The fixed topology of a shaft's JAX build (module docstring); hashable, static.

    **Fields:**

    - `name`: substructure label (`"driving"`, `"driven"`).
    - `E`, `nu`, `rho`: material.
    - `origin`: body-frame position of the shaft's axial coordinate 0, m.
    - `node_names`, `node_kinds`: the condensation nodes, in the case's order.
    - `disk_names`: the disks, in the case's order.
    - `groups`: members (node and disk names) of each position group, nominal order.
    - `breakpoints`: per breakpoint, `("boundary", k)` (after segment k-1; k = 0 is the shaft
      start) or `("group", g)`, in increasing nominal z.
    - `n_sub`: elements between consecutive breakpoints.
    - `element_segment`: segment of each element.
    - `node_fe`, `disk_fe`: FE node of each condensation node / disk.
    - `nominal`: the nominal geometry as plain tuples `(length, d_outer, d_inner, z)`.
    """

    name: str
    E: float
    nu: float
    rho: float
    origin: tuple[float, float, float]
    node_names: tuple[str, ...]
    node_kinds: tuple[str, ...]
    disk_names: tuple[str, ...]
    groups: tuple[tuple[str, ...], ...]
    breakpoints: tuple[tuple[str, int], ...]
    n_sub: tuple[int, ...]
    element_segment: tuple[int, ...]
    node_fe: tuple[int, ...]
    disk_fe: tuple[int, ...]
    nominal: tuple[tuple[float, ...], ...]

    @property
    def n_segments(self) -> int:
        return len(self.nominal[0])

    @property
    def n_fe_nodes(self) -> int:
        return sum(self.n_sub) + 1

    def nominal_geometry(self) -> ShaftGeometry:
        """The nominal geometry as a :class:`ShaftGeometry` of float64 arrays."""
        f = lambda v: jnp.asarray(np.asarray(v, dtype=float).reshape(-1))
        return ShaftGeometry(*(f(v) for v in self.nominal))

    def group_of(self, member: str) -> int | None:
        """Position group holding node or disk `member`, or None (it sits on a boundary)."""
        for g, names in enumerate(self.groups):
            if member in names:
                return g
        return None

    def boundary_of(self, member: str) -> int | None:
        """Segment boundary (0..n_seg) that node or disk `member` sits on, or None."""
        return dict(self._attached).get(member)

    @property
    def _attached(self) -> tuple[tuple[str, int], ...]:
        # members on a segment boundary: recovered from the FE node of the boundary
        fe_of_bp = np.concatenate([[0], np.cumsum(self.n_sub)])
        out = []
        for name, fe in zip(self.node_names + self.disk_names, self.node_fe + self.disk_fe):
            for b, (kind, k) in enumerate(self.breakpoints):
                if kind == "boundary" and fe_of_bp[b] == fe:
                    out.append((name, k))
        return tuple(out)


def shaft_layout(shaft, *, name: str, origin: tuple[float, float, float]) -> ShaftLayout:
    """The fixed topology of the JAX build of a case's shaft (module docstring).

    Reproduces the breakpoints and element counts of `jaxgear.fe.shaft.shaft_fe` with
    `required_z` = the node and disk positions and `max_element_length = shaft.element_length`.

    **Arguments:**

    - `shaft`: a :class:`jaxgear.case.Shaft`.
    - `name`: substructure label.
    - `origin`: body-frame position of the shaft's axial coordinate 0, m.

    **Returns:** a :class:`ShaftLayout`.
    """
    segs = [(float(s.length), float(s.d_outer), float(s.d_inner)) for s in shaft.segments]
    bounds = np.concatenate([[0.0], np.cumsum([s[0] for s in segs])])
    total = float(bounds[-1])
    h = float(shaft.element_length)
    members = [(n.name, float(n.z)) for n in shaft.nodes] + [(d.name, float(d.z)) for d in shaft.disks]
    # breakpoints: boundaries first (they take precedence), then groups of nearby members
    bps: list[list] = [["boundary", k, float(b)] for k, b in enumerate(bounds)]
    groups: list[list[str]] = []
    for mname, z in sorted(members, key=lambda m: m[1]):
        z = min(max(z, 0.0), total)
        zs = np.asarray([bp[2] for bp in bps])
        near = int(np.argmin(np.abs(zs - z)))
        if abs(zs[near] - z) <= Z_TOL:
            if bps[near][0] == "group":
                groups[bps[near][1]].append(mname)
            continue
        groups.append([mname])
        bps.append(["group", len(groups) - 1, z])
    bps.sort(key=lambda bp: bp[2])
    zs = np.asarray([bp[2] for bp in bps])
    n_sub = tuple(max(1, math.ceil((b - a) / h - 1e-9)) for a, b in itertools.pairwise(zs))
    fe_of_bp = np.concatenate([[0], np.cumsum(n_sub)]).astype(int)
    # element segment from the nominal midpoints (as shaft_fe)
    z_nodes = [zs[:1]] + [np.linspace(a, b, n + 1)[1:] for a, b, n in zip(zs[:-1], zs[1:], n_sub)]
    zn = np.concatenate(z_nodes)
    mid = 0.5 * (zn[:-1] + zn[1:])
    seg_idx = np.clip(np.searchsorted(bounds, mid) - 1, 0, len(segs) - 1)

    def fe_node(z):
        return int(fe_of_bp[int(np.argmin(np.abs(zs - min(max(z, 0.0), total))))])

    group_z = [0.0] * len(groups)
    for bp in bps:
        if bp[0] == "group":
            group_z[bp[1]] = bp[2]
    return ShaftLayout(
        name=name,
        E=float(shaft.material.E),
        nu=float(shaft.material.nu),
        rho=float(shaft.material.rho),
        origin=tuple(float(v) for v in origin),
        node_names=tuple(n.name for n in shaft.nodes),
        node_kinds=tuple(n.kind for n in shaft.nodes),
        disk_names=tuple(d.name for d in shaft.disks),
        groups=tuple(tuple(g) for g in groups),
        breakpoints=tuple((bp[0], int(bp[1])) for bp in bps),
        n_sub=n_sub,
        element_segment=tuple(int(k) for k in seg_idx),
        node_fe=tuple(fe_node(float(n.z)) for n in shaft.nodes),
        disk_fe=tuple(fe_node(float(d.z)) for d in shaft.disks),
        nominal=(tuple(s[0] for s in segs), tuple(s[1] for s in segs), tuple(s[2] for s in segs),
                 tuple(group_z)),
    )


def _breakpoint_z(layout: ShaftLayout, geom: ShaftGeometry) -> Float[Array, " b"]:
    bounds = jnp.concatenate([jnp.zeros(1), jnp.cumsum(geom.length)])
    return jnp.stack([bounds[k] if kind == "boundary" else geom.z[k]
                      for kind, k in layout.breakpoints])


def fe_node_positions(layout: ShaftLayout, geom: ShaftGeometry) -> Float[Array, " nodes"]:
    """Axial positions of the FE nodes, m, shape `(n_fe_nodes,)` (even split of each interval)."""
    zb = _breakpoint_z(layout, geom)
    parts = [zb[:1]]
    for t, n in enumerate(layout.n_sub):
        frac = jnp.arange(1, n + 1, dtype=float) / n
        zi = zb[t] + (zb[t + 1] - zb[t]) * frac
        parts.append(zi.at[-1].set(zb[t + 1]))
    return jnp.concatenate(parts)


def geometry_problems(layout: ShaftLayout, geom: ShaftGeometry) -> list[str]:
    """What makes a (concrete) geometry impossible, one line each (empty: valid).

    Names the parameter as `jaxgear.sensitivity` does (`driven.segment2.d_inner`,
    `driving.bearing1.z`, ...).
    """
    out = []
    s = layout.name
    L, do, di = (np.asarray(v, dtype=float) for v in (geom.length, geom.d_outer, geom.d_inner))
    for j in range(L.size):
        tag = f"{s}.segment{j + 1}"
        if not np.isfinite(L[j]) or L[j] <= 0:
            out.append(f"{tag}.length = {float(L[j]):.6g} m must be positive")
        if not np.isfinite(do[j]) or do[j] <= 0:
            out.append(f"{tag}.d_outer = {float(do[j]):.6g} m must be positive")
        if not np.isfinite(di[j]) or di[j] < 0:
            out.append(f"{tag}.d_inner = {float(di[j]):.6g} m must be non-negative")
        elif di[j] >= do[j]:
            out.append(f"{tag}.d_inner = {float(di[j]):.6g} m is not smaller than "
                       f"{tag}.d_outer = {float(do[j]):.6g} m (a bore larger than the shaft)")
    zb = np.asarray(_breakpoint_z(layout, geom))
    label = []
    for kind, k in layout.breakpoints:
        if kind == "boundary":
            label.append("the shaft start" if k == 0 else
                         "the shaft end" if k == L.size else f"the end of {s}.segment{k}")
        else:
            label.append(f"{s}.{layout.groups[k][0]}.z = {float(np.asarray(geom.z)[k]):.6g} m")
    for t in range(zb.size - 1):
        if not zb[t + 1] > zb[t]:
            out.append(f"{label[t + 1]} is not beyond {label[t]} (at {float(zb[t]):.6g} m): the axial "
                       "order of shoulders, nodes and the shaft ends must not change")
    return out


def geometry_valid(layout: ShaftLayout, geom: ShaftGeometry) -> Bool[Array, ""]:
    """`geometry_problems(...) == []` as a traceable boolean (usable inside jit)."""
    zb = _breakpoint_z(layout, geom)
    return (jnp.all(geom.length > 0) & jnp.all(geom.d_outer > 0) & jnp.all(geom.d_inner >= 0)
            & jnp.all(geom.d_inner < geom.d_outer) & jnp.all(jnp.diff(zb) > 0)
            & jnp.all(jnp.isfinite(zb)))


class ShaftRecovery(eqx.Module):
    """What the stress recovery needs from a JAX shaft build (:func:`shaft_recovery`).

    **Fields:** `T` (6 n_fe, 6 n_nodes) the Guyan basis; `Ke` (ne, 12, 12) element
    stiffness; `d_outer`, `d_inner` per element (m); `z` FE node positions (m).
    """

    T: Float[Array, "n r"]
    Ke: Float[Array, "ne 12 12"]
    d_outer: Float[Array, " ne"]
    d_inner: Float[Array, " ne"]
    z: Float[Array, " nodes"]


def _build(layout: ShaftLayout, geom: ShaftGeometry):
    seg = np.asarray(layout.element_segment)
    z = fe_node_positions(layout, geom)
    L_el = jnp.diff(z)
    do, di = geom.d_outer[seg], geom.d_inner[seg]
    kappa = shear_coefficient(layout.nu, geom.d_outer, geom.d_inner)[seg]
    Ke, Me, Ge = element_matrices(L_el, layout.E, layout.nu, layout.rho, do, di, kappa)
    nn = layout.n_fe_nodes
    n = 6 * nn
    dofs = 6 * np.arange(nn - 1)[:, None] + np.arange(12)[None, :]
    r, c = dofs[:, :, None], dofs[:, None, :]
    K = jnp.zeros((n, n)).at[r, c].add(Ke)
    M = jnp.zeros((n, n)).at[r, c].add(Me)
    G = jnp.zeros((n, n)).at[r, c].add(Ge)
    idx = np.asarray(layout.node_fe)
    masters = (6 * idx[:, None] + np.arange(6)[None, :]).ravel()
    is_slave = np.ones(n, dtype=bool)
    is_slave[masters] = False
    slaves = np.flatnonzero(is_slave)
    X = jnp.linalg.solve(K[np.ix_(slaves, slaves)], K[np.ix_(slaves, masters)])
    T = jnp.zeros((n, masters.size)).at[masters, np.arange(masters.size)].set(1.0)
    T = T.at[slaves].set(-X)
    return z, T, K, M, G, Ke, do, di


def shaft_substructure(layout: ShaftLayout, geom: ShaftGeometry) -> ReducedSubstructure:
    """The condensed shaft (Guyan) of `geom`, differentiable in it (module docstring).

    The JAX counterpart of `jaxgear.fe.shaft.condense_shaft(shaft_fe(...), ...)` with
    `n_modes = 0`, as `jaxgear.build` calls it: $K^* = T^\\top K T$, $M_{base} = T^\\top M T$,
    $G_{base} = T^\\top G T$, $L_{base} = T^\\top M R$ and the per-disk matrices from the rows
    of $T$ at each disk's FE node (docs/shafts.md#guyan-condensation).

    **Arguments:**

    - `layout`: from :func:`shaft_layout`.
    - `geom`: a :class:`ShaftGeometry` (valid: :func:`geometry_valid`).

    **Returns:** a `ReducedSubstructure` (unit density scale, disk properties zero: the
    caller sets them), with `E = layout.E` and `E_ref = layout.E`.
    """
    z, T, K, M, G, _, _, _ = _build(layout, geom)
    sym = lambda A: 0.5 * (A + A.T)
    K_r = sym(T.T @ (K @ T))
    M_r = sym(T.T @ (M @ T))
    G_r = T.T @ (G @ T)
    G_r = 0.5 * (G_r - G_r.T)
    o = layout.origin
    nn = z.shape[0]
    pos = jnp.stack([jnp.full(nn, o[0]), jnp.full(nn, o[1]), o[2] + z], axis=1)
    R = rigid_body_vectors(pos)
    L_r = T.T @ (M @ R)
    Mt, Md, Mp, Gp, Lt = [], [], [], [], []
    for j in layout.disk_fe:
        Tj = T[6 * j : 6 * j + 6]
        Mt.append(Tj[0:3].T @ Tj[0:3])
        Md.append(jnp.outer(Tj[3], Tj[3]) + jnp.outer(Tj[4], Tj[4]))
        Mp.append(jnp.outer(Tj[5], Tj[5]))
        Gp.append(jnp.outer(Tj[3], Tj[4]) - jnp.outer(Tj[4], Tj[3]))
        Lt.append(Tj[0:3].T @ R[6 * j : 6 * j + 3])
    r = T.shape[1]
    nd = len(layout.disk_fe)
    stk = lambda xs, shape: jnp.stack(xs) if xs else jnp.zeros((0,) + shape)
    return ReducedSubstructure(
        name=layout.name,
        node_names=layout.node_names,
        node_kinds=layout.node_kinds,
        node_positions=pos[np.asarray(layout.node_fe)],
        K=K_r,
        M_base=M_r,
        Mt=stk(Mt, (r, r)),
        Md=stk(Md, (r, r)),
        Mp=stk(Mp, (r, r)),
        G_base=G_r,
        Gp=stk(Gp, (r, r)),
        L_base=L_r,
        Lt=stk(Lt, (r, 6)),
        density_scale=jnp.asarray(1.0),
        disk_mass=jnp.zeros(nd),
        disk_Id=jnp.zeros(nd),
        disk_Ip=jnp.zeros(nd),
        n_modes=0,
        grounded=False,
        E=jnp.asarray(layout.E),
        E_ref=layout.E,
    )


def shaft_recovery(layout: ShaftLayout, geom: ShaftGeometry) -> ShaftRecovery:
    """The Guyan basis and element data of `geom`, for internal-force recovery.

    With the condensed displacements `q_r` of the shaft, the full beam displacements are
    `T q_r` and the end forces of element `e` are `Ke[e] @ u_e` (docs/shaft-design.md).
    """
    z, T, _, _, _, Ke, do, di = _build(layout, geom)
    return ShaftRecovery(T=T, Ke=Ke, d_outer=do, d_inner=di, z=z)


def shaft_mass(layout: ShaftLayout, geom: ShaftGeometry) -> Float[Array, ""]:
    """Material mass of the shaft, $\\rho\\sum_j \\pi (d_{o,j}^2 - d_{i,j}^2) L_j / 4$, kg."""
    return layout.rho * jnp.sum(0.25 * jnp.pi * (geom.d_outer**2 - geom.d_inner**2) * geom.length)


def as_geometry(layout: ShaftLayout, values: dict | None = None) -> ShaftGeometry:
    """Nominal geometry with entries replaced: keys `("length"|"d_outer"|"d_inner", j)` (0-based
    segment) or `("z", g)` (group), values scalars (JAX or numbers)."""
    geom = layout.nominal_geometry()
    for (field, j), v in (values or {}).items():
        arr = getattr(geom, field)
        geom = eqx.tree_at(lambda g, f=field: getattr(g, f), geom,
                           arr.at[j].set(jnp.asarray(v, dtype=float)))
    return geom


__all__ += ["ShaftRecovery", "as_geometry", "fe_node_positions", "shaft_mass", "shear_coefficient"]
