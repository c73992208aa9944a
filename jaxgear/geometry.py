r"""Differentiable shaft and layout geometry of a built gearbox (docs/shafts.md#differentiable-geometry).

The shafts of a :class:`jaxgear.Gearbox` are rebuilt in JAX (`jaxgear.fe.shaft_jax`) from
geometry parameters, so that the whole pipeline, build of the shafts → Ritz basis → static
equilibrium → time integration → summaries, is differentiable with respect to them:

| name                                      | what (SI)                                          |
|-------------------------------------------|----------------------------------------------------|
| `{shaft}.segment{j}.length`               | length of segment j (1-based, case order), m       |
| `{shaft}.segment{j}.d_outer` / `.d_inner` | outer / bore diameter of segment j, m              |
| `bearing{i}.z` or `bearing_<name>.z`      | axial position of bearing i's (the bearing `<name>`'s) journal node, m |
| `{shaft}.gear.z`                          | axial position of the gear (mesh node and gear body), m |
| `{shaft}.gear_<gear>.z`                   | a gear train's gear `<gear>` on that shaft, m      |
| `{shaft}.{node}.z`                        | axial position of any other condensation node or disk, m |

`{shaft}` is `driving` or `driven`, or on a gear train (`jaxgear.Train`) a shaft's name;
bearings are numbered in the case's (the train's) order. On a train `{shaft}.gear.z` is the
shaft's only gear (a compound shaft with two gears names one, `counter.gear_g3.z`); the
canonical name (:func:`geometry_names`) is `{shaft}.gear_<gear>.z`. A bearing by number and
by name is one parameter: name it once. Positions are measured from the shaft start, as in the
case file (changing a segment length moves the later shoulders and the shaft end, not the
nodes). Selectors in the `eqx.tree_at` style reach the same parameters:
`lambda g: g.driven.segments[1].d_outer` is `driven.segment2.d_outer`,
`lambda g: g.bearings[0].z` is `bearing1.z`, `lambda g: g.driving.gear.z`,
`lambda g: g.driving.nodes["input"].z`; on a train `lambda g: g.idler.segments[0].d_outer`
(or `g.shafts["idler"]`), `lambda g: g.idler.gears["g_idler"].z` (:func:`selector_name`).

**What is rebuilt.** A geometry change rebuilds, inside JAX:

- the shaft substructures whose geometry changes (Timoshenko elements, Guyan condensation),
  keeping the model's density scale, disk masses and inertias and moduli;
- the mesh damping $c_m = 2\zeta_m\sqrt{\bar k_m m_e}$ (of every mesh of a train, with the
  inertias of its own two shafts) and the load-coupling damping, whose equivalent inertias
  the build takes from the shafts' condensed mass (they are rescaled by the square root of
  the new inertia ratio, exactly what a rebuild computes);
- the Ritz basis and its frequencies (below).

What is *not* rebuilt: the casing superelement (its bores stay where the nominal bearings put
them: a moved bearing's journal couples to the nominal bore node) and the tooth-stiffness
model (its gear-body bore is the one of the build; a case with `bore_diameter_mm = 0` takes
the shaft's outer diameter at the gear, and that is frozen at the nominal value).
:func:`rebuild_case` writes the same model as a case file would.

**The Ritz basis.** The basis is recomputed exactly as the build computes it, in JAX: the
undamped modes of the linear system with the mean mesh stiffness (generalised symmetric
eigenproblem by Cholesky), the modes the nominal build kept (by index in ascending
frequency: the selection is fixed at the nominal model, so the basis has a static size), the
static mesh correction vector of each mesh, and the re-diagonalisation. The eigenproblem is
differentiated analytically (:func:`generalized_eigh`, Nelson-type formulas with every mode
of the full condensed system, so the derivative of a kept mode includes its components
along the discarded ones). The derivative is therefore that of the full rebuild as long as
no eigenvalue crosses between the kept and the discarded set; docs/shaft-design.md gives the
measured errors, and those of the two alternatives :func:`with_geometry` also offers (the
nominal basis frozen, or the nominal basis with static correction vectors), which miss them
by orders of magnitude.
"""

from __future__ import annotations

import dataclasses
import math
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .fe.shaft_jax import (
    ShaftGeometry,
    ShaftLayout,
    as_geometry,
    geometry_problems,
    geometry_valid,
    shaft_layout,
    shaft_mass,
    shaft_substructure,
)

__all__ = [
    "BASIS_TREATMENTS",
    "GeometryKey",
    "basis_selection",
    "case_shafts",
    "fresh_build",
    "generalized_eigh",
    "geometry_keys",
    "geometry_names",
    "is_geometry_name",
    "masses",
    "model_layouts",
    "nominal_value",
    "problems",
    "rebuild_case",
    "ritz_basis_jax",
    "selector_name",
    "shaft_geometries",
    "shaft_names",
    "static_corrected_basis",
    "static_correction_vectors",
    "valid",
    "with_geometry",
]

#: `(shaft index, field "length"|"d_outer"|"d_inner"|"z", index)`: the shaft's substructure
#: index (0 driving, 1 driven; a train's shaft order), 0-based segment or position group
GeometryKey = tuple

_SEG_RE = re.compile(r"^([^.\[\]]+)\.segment([1-9][0-9]*)\.(length|d_outer|d_inner)$")
_BZ_RE = re.compile(r"^bearing([1-9][0-9]*)\.z$")
_BZN_RE = re.compile(r"^bearing_([^.\[\]]+)\.z$")
_NZ_RE = re.compile(r"^([^.\[\]]+)\.([^.\[\]]+)\.z$")


def is_geometry_name(name: str) -> bool:
    """Whether `name` has the form of a geometry parameter (module docstring)."""
    return isinstance(name, str) and bool(_SEG_RE.match(name) or _BZ_RE.match(name)
                                          or _BZN_RE.match(name) or _NZ_RE.match(name))


def _is_train(case) -> bool:
    return hasattr(case, "shafts")


def case_shafts(case) -> tuple:
    """The shafts of a case (driving, driven) or of a gear train (its order)."""
    return tuple(case.shafts) if _is_train(case) else (case.driving_shaft, case.driven_shaft)


def shaft_names(model) -> tuple[str, ...]:
    """The names of `model`'s shafts as the parameter names use them: `("driving", "driven")`
    for a two-shaft case, a gear train's shaft names in its order."""
    case = model.case
    if case is None:
        raise ValueError("geometry parameters need a model built by jaxgear.build (model.case "
                         "is None)")
    return tuple(s.name for s in case.shafts) if _is_train(case) else ("driving", "driven")


def _shaft_index(model, shaft: str, name: str) -> int:
    names = shaft_names(model)
    if shaft not in names:
        raise ValueError(f"geometry parameter {name!r}: no shaft {shaft!r}; the shafts are "
                         f"{list(names)}")
    return names.index(shaft)


# ------------------------------------------------------------------------------- layouts


def _shaft_origin(case, which: str, a_w: float) -> tuple[float, float, float]:
    shaft = case.driving_shaft if which == "driving" else case.driven_shaft
    if which == "driving":
        return (0.0, 0.0, float(shaft.z_start))
    g = case.gear_pair.position_angle
    return (a_w * math.cos(g), a_w * math.sin(g), float(shaft.z_start))


def model_layouts(model) -> tuple[ShaftLayout, ...]:
    """The fixed JAX-build topologies of the model's shafts (from `model.case`): the driving
    and driven shafts of a case, every shaft of a gear train in its order."""
    case = model.case
    if case is None:
        raise ValueError("geometry parameters need a model built by jaxgear.build (model.case "
                         "is None)")
    key = id(case)
    hit = _LAYOUTS.get(key)
    if hit is not None and hit[0] is case:
        return hit[1]
    shafts = case_shafts(case)
    # the shaft axes: the node positions (x, y) in the built model
    pos = []
    for i in range(len(shafts)):
        sub = model.substructures[i]
        if isinstance(sub.node_positions, jax.core.Tracer):
            raise ValueError("geometry parameters: call jaxgear.sensitivity functions (or "
                             "jaxgear.geometry.model_layouts) on a concrete model first")
        pos.append(np.asarray(sub.node_positions))
    if _is_train(case):
        out = tuple(shaft_layout(s, name=s.name, origin=(float(pos[i][0, 0]), float(pos[i][0, 1]),
                                                         float(s.z_start)))
                    for i, s in enumerate(shafts))
    else:
        p = pos[1]
        a_w = float(np.hypot(p[0, 0], p[0, 1]))
        out = (shaft_layout(case.driving_shaft, name="driving",
                            origin=_shaft_origin(case, "driving", a_w)),
               shaft_layout(case.driven_shaft, name="driven",
                            origin=(float(p[0, 0]), float(p[0, 1]),
                                    float(case.driven_shaft.z_start))))
    _LAYOUTS[key] = (case, out)
    return out


_LAYOUTS: dict = {}
_SELECTION: dict = {}


# ------------------------------------------------------------------------------- naming


def _bearing_key(model, lay, i: int, name: str) -> GeometryKey:
    b = model.case.bearings[i - 1]
    s = shaft_names(model).index(b.shaft)
    return _member_key(lay, s, b.shaft_node, name)


def _gear_node(model, s: int, member: str, name: str) -> str | None:
    """The node of the gear that `member` names on shaft `s` (`gear`: the case shaft's gear,
    a train shaft's only gear; `gear_<g>`: a train's gear `g`), or None (not a gear name)."""
    case = model.case
    shaft = case_shafts(case)[s]
    if not _is_train(case):
        return shaft.node("gear_mesh").name if member == "gear" else None
    if member == "gear":
        if len(shaft.gears) != 1:
            alts = [f"{shaft.name}.gear_{g.name}.z" for g in shaft.gears]
            raise ValueError(f"geometry parameter {name!r}: shaft {shaft.name!r} carries "
                             f"{len(shaft.gears)} gears; name one of {alts}")
        return shaft.gears[0].node
    if not member.startswith("gear_"):
        return None
    g = member[len("gear_"):]
    for i, sh in enumerate(case.shafts):
        for gear in sh.gears:
            if gear.name == g:
                if i != s:
                    raise ValueError(f"geometry parameter {name!r}: gear {g!r} is on shaft "
                                     f"{sh.name!r}, not {shaft.name!r}")
                return gear.node
    return None


def geometry_keys(model, name: str) -> GeometryKey:
    """The geometry key of parameter `name` (module docstring); ValueError naming it if unknown."""
    lay = model_layouts(model)
    m = _SEG_RE.match(name)
    if m:
        s, j, field = _shaft_index(model, m.group(1), name), int(m.group(2)), m.group(3)
        n = lay[s].n_segments
        if not 1 <= j <= n:
            raise ValueError(f"geometry parameter {name!r}: segment number {j} must be in 1..{n} "
                             f"(the {m.group(1)} shaft has {n} segments)")
        return (s, field, j - 1)
    m = _BZ_RE.match(name)
    if m:
        i = int(m.group(1))
        bearings = model.case.bearings
        if not 1 <= i <= len(bearings):
            raise ValueError(f"geometry parameter {name!r}: bearing number {i} must be in "
                             f"1..{len(bearings)}")
        return _bearing_key(model, lay, i, name)
    m = _BZN_RE.match(name)
    if m:
        bnames = [b.name for b in model.case.bearings]
        if m.group(1) not in bnames:
            raise ValueError(f"geometry parameter {name!r}: no bearing named {m.group(1)!r}; the "
                             f"bearings are {bnames}")
        return _bearing_key(model, lay, bnames.index(m.group(1)) + 1, name)
    m = _NZ_RE.match(name)
    if m:
        s = _shaft_index(model, m.group(1), name)
        member = m.group(2)
        node = _gear_node(model, s, member, name)
        return _member_key(lay, s, member if node is None else node, name)
    raise ValueError(f"unknown geometry parameter {name!r}")


def _member_key(lay, s: int, member: str, name: str) -> GeometryKey:
    layout = lay[s]
    if member not in layout.node_names + layout.disk_names:
        raise ValueError(f"geometry parameter {name!r}: the {layout.name} shaft has no node or "
                         f"disk {member!r}; nodes are {layout.node_names}, disks "
                         f"{layout.disk_names}")
    g = layout.group_of(member)
    if g is None:
        k = layout.boundary_of(member)
        raise ValueError(f"geometry parameter {name!r}: {member!r} sits on a shoulder (the end of "
                         f"{layout.name}.segment{k}) and moves with it; change the segment "
                         "lengths instead")
    return (s, "z", g)


def _position_members(case, s: int) -> tuple[str, ...]:
    """The member part of the position names of shaft `s`, gears first (`gear` of a case
    shaft, `gear_<g>` of each gear of a train shaft), then the nodes and disks."""
    shaft = case_shafts(case)[s]
    gears = (tuple(f"gear_{g.name}" for g in shaft.gears) if _is_train(case) else ("gear",))
    return gears + tuple(n.name for n in shaft.nodes) + tuple(d.name for d in shaft.disks)


def geometry_names(model) -> tuple[str, ...]:
    """Every geometry parameter name of `model`, in a fixed order (one name per key)."""
    case = model.case
    lay = model_layouts(model)
    names = shaft_names(model)
    out = []
    for s, which in enumerate(names):
        for j in range(lay[s].n_segments):
            out += [f"{which}.segment{j + 1}.{f}" for f in ("length", "d_outer", "d_inner")]
    seen = set()
    for i, b in enumerate(case.bearings, start=1):
        try:
            seen.add(geometry_keys(model, f"bearing{i}.z"))
            out.append(f"bearing{i}.z")
        except ValueError:  # on a shoulder
            pass
    for s, which in enumerate(names):
        for nm in _position_members(case, s):
            try:
                key = geometry_keys(model, f"{which}.{nm}.z")
            except ValueError:
                continue
            if key not in seen:
                seen.add(key)
                out.append(f"{which}.{nm}.z")
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class _Seg:
    length: str
    d_outer: str
    d_inner: str


@dataclasses.dataclass(frozen=True)
class _Pos:
    z: str


@dataclasses.dataclass(frozen=True)
class _ShaftNames:
    segments: tuple
    gear: _Pos | None
    nodes: dict
    gears: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class _Names:
    driving: _ShaftNames
    driven: _ShaftNames
    bearings: tuple


class _TrainNames:
    """The selector tree of a gear train: `g.shafts[name]` or `g.<name>` per shaft, and
    `g.bearings[i]`."""

    def __init__(self, shafts: dict, bearings: tuple):
        self.shafts = shafts
        self.bearings = bearings

    def __getattr__(self, name):
        try:
            return self.__dict__["shafts"][name]
        except KeyError:
            raise AttributeError(f"no shaft {name!r}") from None


def selector_name(model, selector) -> str:
    """The parameter name a `tree_at`-style selector picks, e.g.
    `lambda g: g.driven.segments[1].d_outer` → `"driven.segment2.d_outer"`; on a gear train
    `lambda g: g.idler.segments[0].d_outer` (or `g.shafts["idler"]`) →
    `"idler.segment1.d_outer"`, `lambda g: g.idler.gears["g_idler"].z` (or `g.idler.gear.z`
    for a shaft's only gear) → `"idler.gear_g_idler.z"` (module docstring)."""
    case = model.case
    train = _is_train(case)
    shafts = {}
    for which, shaft in zip(shaft_names(model), case_shafts(case)):
        segs = tuple(_Seg(*(f"{which}.segment{j + 1}.{f}" for f in ("length", "d_outer", "d_inner")))
                     for j in range(len(shaft.segments)))
        nodes = {n.name: _Pos(f"{which}.{n.name}.z") for n in shaft.nodes}
        nodes.update({d.name: _Pos(f"{which}.{d.name}.z") for d in shaft.disks})
        if train:
            gears = {g.name: _Pos(f"{which}.gear_{g.name}.z") for g in shaft.gears}
            gear = next(iter(gears.values())) if len(gears) == 1 else None
            shafts[which] = _ShaftNames(segs, gear, nodes, gears)
        else:
            shafts[which] = _ShaftNames(segs, _Pos(f"{which}.gear.z"), nodes)
    bearings = tuple(_Pos(f"bearing{i}.z") for i in range(1, len(case.bearings) + 1))
    tree = (_TrainNames(shafts, bearings) if train
            else _Names(shafts["driving"], shafts["driven"], bearings))
    example = ("lambda g: g.driven.segments[1].d_outer" if not train else
               f"lambda g: g.{shaft_names(model)[0]}.segments[0].d_outer")
    try:
        name = selector(tree)
    except (AttributeError, IndexError, KeyError, TypeError) as e:
        raise ValueError(f"geometry selector {selector!r} does not pick a geometry parameter "
                         f"({type(e).__name__}: {e}); use e.g. {example}") from None
    if not isinstance(name, str):
        raise ValueError(f"geometry selector {selector!r} picks {name!r}, not one parameter "
                         "(end it with .length, .d_outer, .d_inner or .z)")
    return name


def nominal_value(model, key: GeometryKey) -> float:
    """The nominal value of geometry `key` (from the model's case), SI."""
    s, field, j = key
    lay = model_layouts(model)[s]
    return float(lay.nominal[("length", "d_outer", "d_inner", "z").index(field)][j])


def shaft_geometries(model, values: dict | None = None) -> tuple[ShaftGeometry, ...]:
    """Every shaft's geometry: nominal with `values` ({GeometryKey: scalar}) applied."""
    lay = model_layouts(model)
    values = values or {}
    return tuple(as_geometry(lay[s], {(f, j): v for (ss, f, j), v in values.items() if ss == s})
                 for s in range(len(lay)))


def problems(model, values: dict) -> list[str]:
    """Why the geometry `values` ({GeometryKey: concrete scalar}) is impossible (empty if valid)."""
    lay = model_layouts(model)
    geo = shaft_geometries(model, values)
    out = [p for s in range(len(lay)) for p in geometry_problems(lay[s], geo[s])]
    walls = _end_walls(model)
    if walls is not None:
        ((a0, a1), (b0, b1)), tol = walls
        for name, z in _bore_z(model, lay, geo):
            z = float(z)
            if not (a0 - tol <= z <= a1 + tol or b0 - tol <= z <= b1 + tol):
                out.append(f"bearing {name!r}: its bore at z = {z:.6g} m (body frame) leaves the "
                           f"casing's end walls ([{a0:.6g}, {a1:.6g}] or [{b0:.6g}, {b1:.6g}] m): "
                           "a bearing cannot move out of the wall that carries it")
    return out


def _end_walls(model):
    """`(intervals, tol)`: the body-frame z intervals of a box casing's two end walls (which
    carry the bores) and the rounding tolerance of the mesher's bore check, or None for any other casing (whose bores do not follow
    the bearings)."""
    from .case import BoxCasing

    c = getattr(model.case, "casing", None)
    if not isinstance(c, BoxCasing):
        return None
    lo, hi, e = c.center[2] - 0.5 * c.size[2], c.center[2] + 0.5 * c.size[2], c.end_wall
    return ((lo, lo + e), (hi - e, hi)), 1e-12 * max(c.size)


def _bore_z(model, lay, geo):
    """(bearing name, body-frame z of its journal node) for every bearing of the case."""
    names = [x.name for x in lay]
    out = []
    for b in model.case.bearings:
        s = names.index(b.shaft)
        k = next(g for g, members in enumerate(lay[s].groups) if b.shaft_node in members)
        out.append((b.name, lay[s].origin[2] + geo[s].z[k]))
    return out


def valid(model, values: dict):
    """Traceable: the geometry `values` is possible (:func:`problems` is empty)."""
    lay = model_layouts(model)
    geo = shaft_geometries(model, values)
    ok = geometry_valid(lay[0], geo[0])
    for s in range(1, len(lay)):
        ok = ok & geometry_valid(lay[s], geo[s])
    walls = _end_walls(model)
    if walls is not None:
        ((a0, a1), (b0, b1)), tol = walls
        for _, z in _bore_z(model, lay, geo):
            ok = ok & (((z >= a0 - tol) & (z <= a1 + tol)) | ((z >= b0 - tol) & (z <= b1 + tol)))
    return ok


def masses(model, values: dict | None = None) -> Float[Array, " shafts"]:
    """Material mass of every shaft (driving and driven; a train's in its order) for geometry
    `values`, kg (no disks)."""
    lay = model_layouts(model)
    geo = shaft_geometries(model, values)
    return jnp.stack([shaft_mass(lay[s], geo[s]) for s in range(len(lay))])


# ------------------------------------------------------------------------ the eigensolver


@jax.custom_jvp
def generalized_eigh(K: Float[Array, "n n"], M: Float[Array, "n n"]):
    r"""Eigenpairs of $K\phi = \lambda M\phi$ (symmetric, M positive definite), ascending.

    By Cholesky, $M = LL^\top$, and `jnp.linalg.eigh` of $L^{-1}KL^{-\top}$; $\Phi^\top M\Phi
    = I$. Differentiated by the Nelson-type formulas with all modes:
    $\dot\lambda_j = \phi_j^\top(\dot K - \lambda_j\dot M)\phi_j$,
    $\dot\Phi = \Phi C$, $C_{ij} = \phi_i^\top(\dot K - \lambda_j\dot M)\phi_j/(\lambda_j -
    \lambda_i)$, $C_{jj} = -\tfrac12\phi_j^\top\dot M\phi_j$; within a (numerically) degenerate
    pair ($|\lambda_i-\lambda_j| \le 10^{-10}\max|\lambda|$) the rotation is left out
    ($C_{ij} = -\tfrac12\phi_i^\top\dot M\phi_j$), which keeps $\Phi^\top M\Phi = I$.

    **Returns:** `(lam, Phi)`, shapes `(n,)`, `(n, n)`.
    """
    L = jnp.linalg.cholesky(M)
    Li = jax.scipy.linalg.solve_triangular(L, jnp.eye(M.shape[0]), lower=True)
    A = Li @ K @ Li.T
    lam, V = jnp.linalg.eigh(0.5 * (A + A.T))
    return lam, Li.T @ V


@generalized_eigh.defjvp
def _generalized_eigh_jvp(primals, tangents):
    K, M = primals
    dK, dM = tangents
    lam, Phi = generalized_eigh(K, M)
    P = Phi.T @ dK @ Phi
    Q = Phi.T @ dM @ Phi
    dlam = jnp.diag(P) - lam * jnp.diag(Q)
    gap = lam[None, :] - lam[:, None]  # λ_j − λ_i
    tol = 1e-10 * jnp.max(jnp.abs(lam))
    close = jnp.abs(gap) <= tol
    safe = jnp.where(close, 1.0, gap)
    C = jnp.where(close, -0.5 * Q, (P - Q * lam[None, :]) / safe)
    return (lam, Phi), (dlam, Phi @ C)


# --------------------------------------------------------------------------- Ritz basis


def _linear_system(model):
    # as jaxgear.basis: the mean stiffness of every mesh
    M = model.mass_matrix()
    K = model.stiffness_matrix()
    for el, dofs in zip(model.meshes, model.meshes_dofs):
        md = np.asarray(dofs)
        K = K.at[np.ix_(md, md)].add(el.mesh.linearised_stiffness(0.0))
    return 0.5 * (K + K.T), 0.5 * (M + M.T)


def _mesh_vectors(model) -> list:
    """Each mesh's projection vector in full coordinates (jaxgear.basis), `(n,)` each."""
    return [jnp.zeros(model.n_dof).at[np.asarray(dofs)].set(el.mesh.projection(0.0))
            for el, dofs in zip(model.meshes, model.meshes_dofs)]


def basis_selection(model) -> tuple[tuple[int, ...], tuple[bool, ...]]:
    """Indices (ascending) of the modes the build keeps, and per mesh whether it added that
    mesh's static correction: `jaxgear.build`'s selection (`jaxgear.basis.ritz_selection`),
    from the concrete nominal model (cached per case)."""
    key = id(model.case)
    hit = _SELECTION.get(key)
    if hit is not None and hit[0] is model.case:
        return hit[1]
    if isinstance(model.basis, jax.core.Tracer):
        raise ValueError("geometry parameters: the Ritz-basis selection is computed from the "
                         "concrete nominal model; call jaxgear.sensitivities/set_parameters (or "
                         "jaxgear.geometry.basis_selection(model)) outside jit first")
    from .basis import ritz_selection

    keep, corr = ritz_selection(model, model.settings.cutoff_frequency)
    n_keep = len(keep) + sum(corr)
    if n_keep != model.n_modes:
        raise ValueError(f"geometry parameters: the reproduced Ritz selection has {n_keep} vectors "
                         f"but the model's basis has {model.n_modes} (a model not built by "
                         "jaxgear.build, or built with other settings)")
    out = (keep, corr)
    _SELECTION[key] = (model.case, out)
    return out


def ritz_basis_jax(model, selection: tuple[tuple[int, ...], tuple[bool, ...] | bool]):
    """`jaxgear.build`'s Ritz basis of `model` in JAX, differentiable (module docstring).

    **Arguments:**

    - `model`: the gearbox (its current substructures, bearings, mesh).
    - `selection`: from :func:`basis_selection` of the nominal model.

    **Returns:** `(Phi, omega)`: mass-normalised basis `(n, m)` and circular frequencies, rad/s.
    """
    keep, corr = selection
    if isinstance(corr, bool):  # one mesh
        corr = (corr,)
    K, M = _linear_system(model)
    lam, vec = generalized_eigh(K, M)
    Phi = vec[:, np.asarray(keep)]
    if not any(corr):
        return Phi, jnp.sqrt(lam[np.asarray(keep)])
    # one static correction per mesh, in mesh order, each M-orthogonalised against the kept
    # modes and the corrections before it (jaxgear.basis)
    B = Phi
    for Vf, c in zip(_mesh_vectors(model), corr):
        if not c:
            continue
        psi = jnp.linalg.solve(K, Vf)
        psi = psi - B @ (B.T @ (M @ psi))
        psi = psi / jnp.sqrt(psi @ M @ psi)
        B = jnp.concatenate([B, psi[:, None]], axis=1)
    Kr, Mr = B.T @ K @ B, B.T @ M @ B
    lam_r, X = generalized_eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
    return B @ X, jnp.sqrt(lam_r)


# ------------------------------------------------------------------------ the model


def static_correction_vectors(model, keys) -> tuple[np.ndarray, int]:
    r"""Static correction vectors of the nominal basis for the geometry parameters `keys`.

    For each parameter $p_k$ and each load direction $f$ of the static state (each mesh's
    direction and the three body-load translations), the first-order change of the static
    response, $\partial u/\partial p_k = -K^{-1}(\partial K/\partial p_k)K^{-1} f$, at the
    nominal geometry ($\partial K/\partial p_k$ by forward mode through the JAX shaft build);
    made M-orthogonal to the nominal basis and M-orthonormalised, the directions below
    1e-10 of the largest dropped. Returns `(Psi, n_keep)`: the vectors, concrete NumPy
    `(n, r)`, and how many Ritz vectors of `[basis, Psi]` lie at or below the nominal basis's
    highest frequency at the nominal geometry (the ones :func:`static_corrected_basis` keeps).
    Cached per case and keys: call it once outside `jit`.
    """
    key = (id(model.case), tuple(keys))
    hit = _STATIC.get(key)
    if hit is not None and hit[0] is model.case:
        return hit[1]
    if isinstance(model.basis, jax.core.Tracer):
        raise ValueError("geometry parameters: the static correction vectors are computed from "
                         "the concrete nominal model; call jaxgear.geometry."
                         "static_correction_vectors(model, keys) outside jit first")
    import scipy.linalg

    K0, M0 = (np.asarray(a) for a in _linear_system(model))
    F = np.concatenate([np.stack([np.asarray(v) for v in _mesh_vectors(model)], axis=1),
                        np.asarray(model.body_load_matrix())[:, :3]], axis=1)
    U = np.linalg.solve(K0, F)
    cols = []
    for k in keys:
        p0 = jnp.asarray(nominal_value(model, k))
        dK = jax.jvp(lambda p, k=k: _linear_system(with_geometry(model, {k: p}, basis="nominal"))[0],
                     (p0,), (jnp.ones_like(p0),))[1]
        cols.append(np.linalg.solve(K0, np.asarray(dK) @ U))
    P0 = np.asarray(model.basis)
    R = np.concatenate(cols, axis=1)
    R = R - P0 @ (P0.T @ (M0 @ R))
    s, W = np.linalg.eigh(0.5 * (R.T @ M0 @ R + (R.T @ M0 @ R).T))
    keep = s > 1e-10 * s.max()
    Psi = R @ (W[:, keep] / np.sqrt(s[keep]))
    # the Ritz vectors above the nominal basis's highest frequency are left out (they would
    # set the explicit time step): count them at the nominal geometry
    B = np.concatenate([P0, Psi], axis=1)
    lam = scipy.linalg.eigh(B.T @ K0 @ B, B.T @ M0 @ B, eigvals_only=True)
    n_keep = int(np.sum(np.sqrt(np.maximum(lam, 0.0)) <= float(np.max(model.basis_omega)) * (1 + 1e-9)))
    out = (Psi, n_keep)
    _STATIC[key] = (model.case, out)
    return out


_STATIC: dict = {}


def static_corrected_basis(model, Phi0: Float[Array, "n m"], Psi: Float[Array, "n r"],
                           n_keep: int):
    """Rayleigh–Ritz of `model`'s linear system on the fixed basis `[Phi0, Psi]` (the nominal
    basis and its static correction vectors, :func:`static_correction_vectors`), the lowest
    `n_keep` Ritz vectors kept.

    **Returns:** `(Phi, omega)` of `n_keep` vectors, mass-normalised, rad/s.
    """
    K, M = _linear_system(model)
    B = jnp.concatenate([Phi0, jnp.asarray(Psi)], axis=1)
    Kr, Mr = B.T @ K @ B, B.T @ M @ B
    lam, X = generalized_eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
    return B @ X[:, :n_keep], jnp.sqrt(lam[:n_keep])


#: the basis treatments of :func:`with_geometry`
BASIS_TREATMENTS = ("eigen", "nominal", "static")


def _rotation_inertia(sub):
    i = np.arange(5, 6 * len(sub.node_names), 6)
    return jnp.sum(sub.M[np.ix_(i, i)])


def with_geometry(model, values: dict, *, basis: bool | str = True):
    """`model` with its shafts rebuilt for the geometry `values` (module docstring).

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox` (concrete: the layouts and the basis selection
      come from it; under `jit`, call this once outside first).
    - `values`: `{GeometryKey: scalar}` (SI; JAX scalars differentiate). Keys not given keep
      their nominal (case) value.
    - `basis`: how the Ritz basis follows the geometry: `"eigen"` or True (default): rebuilt
      by the differentiated eigenproblem (module docstring); `"nominal"` or False: the
      model's basis kept (frozen); `"static"`: the model's basis plus the static correction
      vectors of the parameters in `values` (:func:`static_correction_vectors`), with the
      modes re-diagonalised on that fixed basis. docs/shaft-design.md compares their
      gradient errors.

    **Returns:** the rebuilt :class:`jaxgear.Gearbox` (same shapes). Its `case` is the
    rebuilt case (:func:`rebuild_case`) when every value is concrete.
    """
    basis = {True: "eigen", False: "nominal"}.get(basis, basis)
    if basis not in BASIS_TREATMENTS:
        raise ValueError(f"with_geometry: basis={basis!r} must be one of {BASIS_TREATMENTS}")
    lay = model_layouts(model)
    selection = basis_selection(model) if basis == "eigen" else None
    geo = shaft_geometries(model, values)
    subs = list(model.substructures)
    for s in range(len(lay)):
        if not any(k[0] == s for k in values):
            continue
        old = subs[s]
        new = shaft_substructure(lay[s], geo[s])
        subs[s] = eqx.tree_at(
            lambda x: (x.density_scale, x.disk_mass, x.disk_Id, x.disk_Ip, x.E), new,
            (old.density_scale, old.disk_mass, old.disk_Id, old.disk_Ip, old.E))
    if _is_train(model.case):
        out = _train_damping(model, tuple(subs), len(lay))
    else:
        g = model.mesh.mesh.geometry
        I_old = [_rotation_inertia(model.substructures[s]) for s in (0, 1)]
        I_new = [_rotation_inertia(subs[s]) for s in (0, 1)]
        me = lambda I: I[0] * I[1] / (I[0] * g.rb2**2 + I[1] * g.rb1**2)
        z1, z2 = model.teeth
        jout = lambda I: I[1] + I[0] * (z2 / z1) ** 2
        out = eqx.tree_at(
            lambda m: (m.substructures, m.mesh.mesh.c_m, m.load_damping), model,
            (tuple(subs), model.mesh.mesh.c_m * jnp.sqrt(me(I_new) / me(I_old)),
             model.load_damping * jnp.sqrt(jout(I_new) / jout(I_old))))
    if basis == "eigen":
        Phi, omega = ritz_basis_jax(out, selection)
        out = eqx.tree_at(lambda m: (m.basis, m.basis_omega), out, (Phi, omega))
    elif basis == "static":
        Psi, n_keep = static_correction_vectors(model, tuple(values))
        Phi, omega = static_corrected_basis(out, model.basis, Psi, n_keep)
        out = eqx.tree_at(lambda m: (m.basis, m.basis_omega), out, (Phi, omega))
    concrete = all(not isinstance(v, jax.core.Tracer) for v in values.values())
    if concrete and values:
        new_case = rebuild_case(model, {k: float(v) for k, v in values.items()})
        out = dataclasses.replace(out, case=new_case)
        _LAYOUTS[id(new_case)] = (new_case, lay)
        if selection is not None:
            _SELECTION[id(new_case)] = (new_case, selection)
    return out


def _substructure_of(model, dof: int) -> int:
    return max(i for i, o in enumerate(model.offsets) if o <= dof)


def _train_damping(model, subs: tuple, n_shafts: int):
    """A gear train's model with the substructures `subs`, its meshes' damping and the load
    coupling's damping following the new rotation inertias as `jaxgear.build_train` computes
    them: $c_{m,k}$ with the inertias of mesh k's two shafts, the load damping with the whole
    train's inertia reflected to the reaction output's shaft."""
    I_old = [_rotation_inertia(model.substructures[s]) for s in range(n_shafts)]
    I_new = [_rotation_inertia(subs[s]) for s in range(n_shafts)]
    c_new = []
    for dofs, el in zip(model.meshes_dofs, (model.mesh, *(model.extra_meshes or ()))):
        ia, ib = _substructure_of(model, dofs[0]), _substructure_of(model, dofs[6])
        g = el.mesh.geometry
        me = lambda I, ia=ia, ib=ib, g=g: I[ia] * I[ib] / (I[ia] * g.rb2**2 + I[ib] * g.rb1**2)
        c_new.append(el.mesh.c_m * jnp.sqrt(me(I_new) / me(I_old)))
    r = model.shaft_ratios
    i_out = _substructure_of(model, model.output_dof)

    def jout(I):
        return I[i_out] + sum(I[i] * (1.0 / (r[i_out] / r[i])) ** 2
                              for i in range(n_shafts) if i != i_out)

    return eqx.tree_at(
        lambda m: (m.substructures, m.mesh.mesh.c_m, *(e.mesh.c_m for e in m.extra_meshes or ()),
                   m.load_damping), model,
        (subs, *c_new, model.load_damping * jnp.sqrt(jout(I_new) / jout(I_old))))


def rebuild_case(model, values: dict):
    """The case of `model` with the geometry `values` ({GeometryKey: float}) written in.

    Segment lengths and diameters are replaced, position groups move their nodes and disks,
    and a gear-body bore taken from the shaft (`bore_diameter_mm = 0`) is written out at its
    nominal value, so that `jaxgear.build` of the result reproduces the JAX rebuild (except
    the casing, which `jaxgear.build` re-meshes with the bores at the new bearing positions).
    """
    case = model.case
    lay = model_layouts(model)
    geo = shaft_geometries(model, values)
    shafts = []
    for s, shaft in enumerate(case_shafts(case)):
        layout, g = lay[s], geo[s]
        L, do, di, zg = (np.asarray(v, dtype=float) for v in (g.length, g.d_outer, g.d_inner, g.z))
        bounds = np.concatenate([[0.0], np.cumsum(L)])

        def z_of(member, old, layout=layout, zg=zg, bounds=bounds):
            grp = layout.group_of(member)
            if grp is not None:
                return float(zg[grp])
            k = layout.boundary_of(member)
            return float(bounds[k]) if k is not None else old

        segs = tuple(dataclasses.replace(seg, length=float(L[j]), d_outer=float(do[j]),
                                         d_inner=float(di[j]))
                     for j, seg in enumerate(shaft.segments))
        nodes = tuple(dataclasses.replace(n, z=z_of(n.name, n.z)) for n in shaft.nodes)
        disks = tuple(dataclasses.replace(d, z=z_of(d.name, d.z)) for d in shaft.disks)
        shafts.append(dataclasses.replace(shaft, segments=segs, nodes=nodes, disks=disks))
    if _is_train(case):
        meshes = []
        for m in case.meshes:
            bores = {}
            for k, gear in ((1, m.gear_a), (2, m.gear_b)):
                if getattr(m.pair, f"bore_diameter{k}") <= 0:
                    i, gr = case.gear(gear)
                    sh = case.shafts[i]
                    bores[f"bore_diameter{k}"] = _diameter_at_gear(
                        sh, next(n.z for n in sh.nodes if n.name == gr.node))
            meshes.append(dataclasses.replace(m, pair=dataclasses.replace(m.pair, **bores)))
        return dataclasses.replace(case, shafts=tuple(shafts), meshes=tuple(meshes))
    gp = case.gear_pair
    bores = {}
    for k, shaft in ((1, case.driving_shaft), (2, case.driven_shaft)):
        if getattr(gp, f"bore_diameter{k}") <= 0:
            bores[f"bore_diameter{k}"] = _diameter_at_gear(shaft)
    return dataclasses.replace(case, driving_shaft=shafts[0], driven_shaft=shafts[1],
                               gear_pair=dataclasses.replace(gp, **bores))


def _diameter_at_gear(shaft, z: float | None = None) -> float:
    """Outer diameter of the segment under the gear (at axial position `z`, default the first
    gear-mesh node): the build's default gear bore."""
    z = shaft.node("gear_mesh").z if z is None else z
    end = 0.0
    for seg in shaft.segments:
        end += seg.length
        if z < end:
            return seg.d_outer
    return shaft.segments[-1].d_outer


def fresh_build(model, values: dict, *, keep_casing: bool = True, cache_dir=None):
    """A fresh `jaxgear.build` (NumPy/SciPy) of the geometry `values` ({GeometryKey: float}).

    **Arguments:**

    - `model`: the nominal model.
    - `values`: the geometry, SI.
    - `keep_casing`: swap the nominal casing superelement back in (and recompute the Ritz
      basis as the build does), which is the model :func:`with_geometry` represents; False
      keeps the casing that the build re-meshed with the bores at the new bearing positions.
    - `cache_dir`: casing cache of the build.

    **Returns:** the built :class:`jaxgear.Gearbox`.
    """
    from ._build import build, ritz_basis

    new = build(rebuild_case(model, values), cache_dir=cache_dir)
    n_sh = len(model_layouts(model))
    if not keep_casing or len(model.substructures) <= n_sh:
        return new
    subs = (*new.substructures[:n_sh], *model.substructures[n_sh:])
    new = dataclasses.replace(new, substructures=subs)
    Phi, omega = ritz_basis(new, new.settings.cutoff_frequency)
    return dataclasses.replace(new, basis=jnp.asarray(Phi), basis_omega=jnp.asarray(omega))
