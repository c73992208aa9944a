r"""Differentiable shaft and layout geometry of a built gearbox (docs/shafts.md#differentiable-geometry).

The shafts of a :class:`jaxgear.Gearbox` are rebuilt in JAX (`jaxgear.fe.shaft_jax`) from
geometry parameters, so that the whole pipeline, build of the shafts → Ritz basis → static
equilibrium → time integration → summaries, is differentiable with respect to them:

| name                                      | what (SI)                                          |
|-------------------------------------------|----------------------------------------------------|
| `{shaft}.segment{j}.length`               | length of segment j (1-based, case order), m       |
| `{shaft}.segment{j}.d_outer` / `.d_inner` | outer / bore diameter of segment j, m              |
| `bearing{i}.z`                            | axial position of bearing i's journal node, m      |
| `{shaft}.gear.z`                          | axial position of the gear (mesh node and gear body), m |
| `{shaft}.{node}.z`                        | axial position of any other condensation node or disk, m |

`{shaft}` is `driving` or `driven`; positions are measured from the shaft start, as in the
case file (changing a segment length moves the later shoulders and the shaft end, not the
nodes). Selectors in the `eqx.tree_at` style reach the same parameters:
`lambda g: g.driven.segments[1].d_outer` is `driven.segment2.d_outer`,
`lambda g: g.bearings[0].z` is `bearing1.z`, `lambda g: g.driving.gear.z`,
`lambda g: g.driving.nodes["input"].z` (:func:`selector_name`).

**What is rebuilt.** A geometry change rebuilds, inside JAX:

- the two shaft substructures (Timoshenko elements, Guyan condensation), keeping the model's
  density scale, disk masses and inertias and moduli;
- the mesh damping $c_m = 2\zeta_m\sqrt{\bar k_m m_e}$ and the load-coupling damping, whose
  equivalent inertias the build takes from the shafts' condensed mass (they are rescaled by
  the square root of the new inertia ratio, exactly what a rebuild computes);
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
static mesh correction vector, and the re-diagonalisation. The eigenproblem is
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
    "static_corrected_basis",
    "static_correction_vectors",
    "valid",
    "with_geometry",
]

#: `(shaft index 0|1, field "length"|"d_outer"|"d_inner"|"z", index)` (0-based segment or group)
GeometryKey = tuple

_SHAFT = {"driving": 0, "driven": 1}
_SEG_RE = re.compile(r"^(driving|driven)\.segment([1-9][0-9]*)\.(length|d_outer|d_inner)$")
_BZ_RE = re.compile(r"^bearing([1-9][0-9]*)\.z$")
_NZ_RE = re.compile(r"^(driving|driven)\.([^.\[\]]+)\.z$")


def is_geometry_name(name: str) -> bool:
    """Whether `name` has the form of a geometry parameter (module docstring)."""
    return isinstance(name, str) and bool(_SEG_RE.match(name) or _BZ_RE.match(name)
                                          or _NZ_RE.match(name))


# ------------------------------------------------------------------------------- layouts


def _shaft_origin(case, which: str, a_w: float) -> tuple[float, float, float]:
    shaft = case.driving_shaft if which == "driving" else case.driven_shaft
    if which == "driving":
        return (0.0, 0.0, float(shaft.z_start))
    g = case.gear_pair.position_angle
    return (a_w * math.cos(g), a_w * math.sin(g), float(shaft.z_start))


def model_layouts(model) -> tuple[ShaftLayout, ShaftLayout]:
    """The fixed JAX-build topologies of the model's two shafts (from `model.case`)."""
    case = model.case
    if case is None:
        raise ValueError("geometry parameters need a model built by jaxgear.build (model.case "
                         "is None)")
    key = id(case)
    hit = _LAYOUTS.get(key)
    if hit is not None and hit[0] is case:
        return hit[1]
    # the driven shaft's axis: its node positions in the built model (x, y)
    sub = model.substructures[1]
    p = None if isinstance(sub.node_positions, jax.core.Tracer) else np.asarray(sub.node_positions)
    if p is None:
        raise ValueError("geometry parameters: call jaxgear.sensitivity functions (or "
                         "jaxgear.geometry.model_layouts) on a concrete model first")
    a_w = float(np.hypot(p[0, 0], p[0, 1]))
    out = (shaft_layout(case.driving_shaft, name="driving",
                        origin=_shaft_origin(case, "driving", a_w)),
           shaft_layout(case.driven_shaft, name="driven", origin=(float(p[0, 0]), float(p[0, 1]),
                                                                  float(case.driven_shaft.z_start))))
    _LAYOUTS[key] = (case, out)
    return out


_LAYOUTS: dict = {}
_SELECTION: dict = {}


# ------------------------------------------------------------------------------- naming


def geometry_keys(model, name: str) -> GeometryKey:
    """The geometry key of parameter `name` (module docstring); ValueError naming it if unknown."""
    lay = model_layouts(model)
    m = _SEG_RE.match(name)
    if m:
        s, j, field = _SHAFT[m.group(1)], int(m.group(2)), m.group(3)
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
        b = bearings[i - 1]
        return _member_key(lay, _SHAFT[b.shaft], b.shaft_node, name)
    m = _NZ_RE.match(name)
    if m:
        s = _SHAFT[m.group(1)]
        member = m.group(2)
        if member == "gear":
            shaft = model.case.driving_shaft if s == 0 else model.case.driven_shaft
            member = shaft.node("gear_mesh").name
        return _member_key(lay, s, member, name)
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


def geometry_names(model) -> tuple[str, ...]:
    """Every geometry parameter name of `model`, in a fixed order (one name per key)."""
    case = model.case
    lay = model_layouts(model)
    out = []
    for s, which in enumerate(("driving", "driven")):
        for j in range(lay[s].n_segments):
            out += [f"{which}.segment{j + 1}.{f}" for f in ("length", "d_outer", "d_inner")]
    seen = set()
    for i, b in enumerate(case.bearings, start=1):
        try:
            seen.add(geometry_keys(model, f"bearing{i}.z"))
            out.append(f"bearing{i}.z")
        except ValueError:  # on a shoulder
            pass
    for s, which in enumerate(("driving", "driven")):
        shaft = case.driving_shaft if s == 0 else case.driven_shaft
        for nm in ("gear",) + tuple(n.name for n in shaft.nodes) + tuple(d.name for d in shaft.disks):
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
    gear: _Pos
    nodes: dict


@dataclasses.dataclass(frozen=True)
class _Names:
    driving: _ShaftNames
    driven: _ShaftNames
    bearings: tuple


def selector_name(model, selector) -> str:
    """The parameter name a `tree_at`-style selector picks, e.g.
    `lambda g: g.driven.segments[1].d_outer` → `"driven.segment2.d_outer"` (module docstring)."""
    case = model.case
    shafts = []
    for which, shaft in (("driving", case.driving_shaft), ("driven", case.driven_shaft)):
        segs = tuple(_Seg(*(f"{which}.segment{j + 1}.{f}" for f in ("length", "d_outer", "d_inner")))
                     for j in range(len(shaft.segments)))
        nodes = {n.name: _Pos(f"{which}.{n.name}.z") for n in shaft.nodes}
        nodes.update({d.name: _Pos(f"{which}.{d.name}.z") for d in shaft.disks})
        shafts.append(_ShaftNames(segs, _Pos(f"{which}.gear.z"), nodes))
    tree = _Names(shafts[0], shafts[1],
                  tuple(_Pos(f"bearing{i}.z") for i in range(1, len(case.bearings) + 1)))
    try:
        name = selector(tree)
    except (AttributeError, IndexError, KeyError, TypeError) as e:
        raise ValueError(f"geometry selector {selector!r} does not pick a geometry parameter "
                         f"({type(e).__name__}: {e}); use e.g. lambda g: g.driven.segments[1].d_outer"
                         ) from None
    if not isinstance(name, str):
        raise ValueError(f"geometry selector {selector!r} picks {name!r}, not one parameter "
                         "(end it with .length, .d_outer, .d_inner or .z)")
    return name


def nominal_value(model, key: GeometryKey) -> float:
    """The nominal value of geometry `key` (from the model's case), SI."""
    s, field, j = key
    lay = model_layouts(model)[s]
    return float(lay.nominal[("length", "d_outer", "d_inner", "z").index(field)][j])


def shaft_geometries(model, values: dict | None = None) -> tuple[ShaftGeometry, ShaftGeometry]:
    """Both shafts' geometry: nominal with `values` ({GeometryKey: scalar}) applied."""
    lay = model_layouts(model)
    values = values or {}
    return tuple(as_geometry(lay[s], {(f, j): v for (ss, f, j), v in values.items() if ss == s})
                 for s in (0, 1))


def problems(model, values: dict) -> list[str]:
    """Why the geometry `values` ({GeometryKey: concrete scalar}) is impossible (empty if valid)."""
    lay = model_layouts(model)
    geo = shaft_geometries(model, values)
    return [p for s in (0, 1) for p in geometry_problems(lay[s], geo[s])]


def valid(model, values: dict):
    """Traceable: the geometry `values` is possible (:func:`problems` is empty)."""
    lay = model_layouts(model)
    geo = shaft_geometries(model, values)
    return geometry_valid(lay[0], geo[0]) & geometry_valid(lay[1], geo[1])


def masses(model, values: dict | None = None) -> Float[Array, " 2"]:
    """Material mass of the driving and driven shafts for geometry `values`, kg (no disks)."""
    lay = model_layouts(model)
    geo = shaft_geometries(model, values)
    return jnp.stack([shaft_mass(lay[s], geo[s]) for s in (0, 1)])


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
    M = model.mass_matrix()
    K = model.stiffness_matrix()
    md = np.asarray(model.mesh_dofs)
    K = K.at[np.ix_(md, md)].add(model.mesh.mesh.linearised_stiffness(0.0))
    return 0.5 * (K + K.T), 0.5 * (M + M.T)


def _mesh_vector(model):
    md = np.asarray(model.mesh_dofs)
    return jnp.zeros(model.n_dof).at[md].set(model.mesh.mesh.projection(0.0))


def basis_selection(model) -> tuple[tuple[int, ...], bool]:
    """Indices (ascending) of the modes the build keeps, and whether it added the static mesh
    correction: `jaxgear.build`'s selection, reproduced from the concrete nominal model (cached
    per case)."""
    key = id(model.case)
    hit = _SELECTION.get(key)
    if hit is not None and hit[0] is model.case:
        return hit[1]
    if isinstance(model.basis, jax.core.Tracer):
        raise ValueError("geometry parameters: the Ritz-basis selection is computed from the "
                         "concrete nominal model; call jaxgear.sensitivities/set_parameters (or "
                         "jaxgear.geometry.basis_selection(model)) outside jit first")
    import scipy.linalg

    K, M = (np.asarray(a) for a in _linear_system(model))
    lam, vec = scipy.linalg.eigh(K, M)
    w = np.sqrt(np.maximum(lam, 0.0))
    f = w / (2 * np.pi)
    md = np.asarray(model.mesh_dofs)
    V = np.asarray(model.mesh.mesh.projection(0.0))
    kbar = float(model.mesh.mesh.stiffness.mean(0.0))
    frac = kbar * (V @ vec[md, :]) ** 2 / np.maximum(w, 1e-300) ** 2
    cutoff = model.settings.cutoff_frequency
    keep = (f <= cutoff) | ((frac >= 0.02) & (f <= 4.0 * cutoff))
    keep[:6] = True
    Phi = vec[:, keep]
    Vf = np.asarray(_mesh_vector(model))
    psi0 = np.linalg.solve(K, Vf)
    psi = psi0 - Phi @ (Phi.T @ (M @ psi0))
    corr = bool(np.sqrt(psi @ M @ psi) > 1e-12 * np.sqrt(psi0 @ M @ psi0))
    n_keep = int(keep.sum()) + int(corr)
    if n_keep != model.n_modes:
        raise ValueError(f"geometry parameters: the reproduced Ritz selection has {n_keep} vectors "
                         f"but the model's basis has {model.n_modes} (a model not built by "
                         "jaxgear.build, or built with other settings)")
    out = (tuple(int(i) for i in np.flatnonzero(keep)), corr)
    _SELECTION[key] = (model.case, out)
    return out


def ritz_basis_jax(model, selection: tuple[tuple[int, ...], bool]):
    """`jaxgear.build`'s Ritz basis of `model` in JAX, differentiable (module docstring).

    **Arguments:**

    - `model`: the gearbox (its current substructures, bearings, mesh).
    - `selection`: from :func:`basis_selection` of the nominal model.

    **Returns:** `(Phi, omega)`: mass-normalised basis `(n, m)` and circular frequencies, rad/s.
    """
    keep, corr = selection
    K, M = _linear_system(model)
    lam, vec = generalized_eigh(K, M)
    Phi = vec[:, np.asarray(keep)]
    if not corr:
        return Phi, jnp.sqrt(lam[np.asarray(keep)])
    psi = jnp.linalg.solve(K, _mesh_vector(model))
    psi = psi - Phi @ (Phi.T @ (M @ psi))
    psi = psi / jnp.sqrt(psi @ M @ psi)
    B = jnp.concatenate([Phi, psi[:, None]], axis=1)
    Kr, Mr = B.T @ K @ B, B.T @ M @ B
    lam_r, X = generalized_eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
    return B @ X, jnp.sqrt(lam_r)


# ------------------------------------------------------------------------ the model


def static_correction_vectors(model, keys) -> tuple[np.ndarray, int]:
    r"""Static correction vectors of the nominal basis for the geometry parameters `keys`.

    For each parameter $p_k$ and each load direction $f$ of the static state (the mesh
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
    F = np.concatenate([np.asarray(_mesh_vector(model))[:, None],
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
    for s in (0, 1):
        if not any(k[0] == s for k in values):
            continue
        old = subs[s]
        new = shaft_substructure(lay[s], geo[s])
        subs[s] = eqx.tree_at(
            lambda x: (x.density_scale, x.disk_mass, x.disk_Id, x.disk_Ip, x.E), new,
            (old.density_scale, old.disk_mass, old.disk_Id, old.disk_Ip, old.E))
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
    gp = case.gear_pair
    bores = {}
    for k, shaft in ((1, case.driving_shaft), (2, case.driven_shaft)):
        if getattr(gp, f"bore_diameter{k}") <= 0:
            bores[f"bore_diameter{k}"] = _diameter_at_gear(shaft)
    shafts = []
    for s, shaft in ((0, case.driving_shaft), (1, case.driven_shaft)):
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
    return dataclasses.replace(case, driving_shaft=shafts[0], driven_shaft=shafts[1],
                               gear_pair=dataclasses.replace(gp, **bores))


def _diameter_at_gear(shaft) -> float:
    """Outer diameter of the segment under the gear-mesh node (the build's default gear bore)."""
    z = shaft.node("gear_mesh").z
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
    if not keep_casing or len(model.substructures) < 3:
        return new
    subs = (new.substructures[0], new.substructures[1], model.substructures[2])
    new = dataclasses.replace(new, substructures=subs)
    Phi, omega = ritz_basis(new, new.settings.cutoff_frequency)
    return dataclasses.replace(new, basis=jnp.asarray(Phi), basis_omega=jnp.asarray(omega))
