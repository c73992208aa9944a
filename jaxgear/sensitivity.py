r"""Sensitivities of summary metrics to model parameters (docs/api/gradients.md).

A *parameter* is a named scalar of the model or the maneuver; `wrt` lists them by name:

| name                                   | what (SI)                                   | model leaf                     |
|----------------------------------------|---------------------------------------------|--------------------------------|
| `bearing{i}.k_radial` / `.c_radial`    | radial stiffness N/m / damping N·s/m        | `bearings[i-1].k[0:2]` / `.c`  |
| `bearing{i}.k_axial` / `.c_axial`      | axial stiffness N/m / damping N·s/m         | `k[2]` / `c[2]`                |
| `bearing{i}.k_tilt` / `.c_tilt`        | tilting stiffness N·m/rad / N·m·s/rad       | `k[3:5]` / `c[3:5]`            |
| `bearing{i}.k_torsion`                 | torsional stiffness N·m/rad                 | `k[5]`                         |
| `{shaft}.disk_mass`, `.disk_Id`, `.disk_Ip` | disk mass kg, diametral / polar inertia kg·m² | `substructures[s].disk_*[0]` |
| `{shaft}.disk_mass[j]` (etc.)          | the same for disk `j` of a multi-disk shaft |                                |
| `{shaft}.density_scale`                | material density / nominal density, -       | `substructures[s].density_scale` |
| `overload`                             | level-flight overload $a_e$, m/s²           | `LevelFlight.accel`            |
| `mesh.damping_ratio`                   | mesh damping ratio $\zeta_m$, -             | `mesh.mesh.c_m` (below)        |
| `mesh.te_amplitude`                    | first TE harmonic $A_1$, m (all harmonics scaled with it) | `mesh.mesh.error.amplitudes` |
| `mesh.te_amplitude{k}`                 | TE harmonic $A_k$ alone, m                  | `amplitudes[k-1]`              |
| `input_torque`, `load_stiffness`, `modal_damping_ratio` | N·m, N·m/rad, -            | `Gearbox` fields               |
| `{shaft}.segment{j}.length`, `.d_outer`, `.d_inner` | segment j (1-based) length / diameters, m | shafts rebuilt (below) |
| `bearing{i}.z`, `bearing_<name>.z`, `{shaft}.gear.z`, `{shaft}.gear_<gear>.z`, `{shaft}.{node}.z` | axial positions from the shaft start, m | shafts rebuilt (below) |

**Geometry parameters** (docs/shafts.md#differentiable-geometry) are not stored in the model:
setting them rebuilds the shafts, the mesh and load-coupling damping and the Ritz basis in JAX
(:func:`jaxgear.geometry.with_geometry`), once for all the geometry parameters of a call, after
the other parameters are set. Their value is the case's (`model.case`). A `wrt` entry can also
be a selector in the `eqx.tree_at` style, `lambda g: g.driven.segments[1].d_outer`
(:func:`jaxgear.geometry.selector_name`).

`{shaft}` is `driving`, `driven` or `casing` (substructures 0, 1, 2); bearings are numbered
1..4 as in docs/api/index.md.

**Gear trains** (docs/gear-trains.md#sensitivities-and-design): `{shaft}` is a shaft name of
the train (or `casing`); bearings are numbered 1..n in the train's bearing order or named,
`bearing_<name>.k_radial` (the same parameter as its number: name it once); `mesh.*` is the
first mesh and `mesh_<name>.damping_ratio`, `mesh_<name>.te_amplitude[k]` any mesh by name
($c_m$ of each mesh with the inertias of its own two shafts). The metrics are the train's
summary names, per-mesh `mesh_<name>_...` and by-name `bearing_<name>_...` included
(:func:`jaxgear.metrics.model_summary_names`). Shaft geometry parameters name the train's
shafts, `idler.segment2.d_outer`, `bearing_idler_front.z` (or by number), and its gears,
`idler.gear_g_idler.z` (`idler.gear.z` for a shaft's only gear; :mod:`jaxgear.geometry`).

A parameter that covers several entries of an array (radial = x and y,
tilt = θx and θy) is their common value: setting it to `p` shifts every entry of the group by
`p - p0` (`p0` = the first entry), so equal entries stay equal and the derivative is the sum of
the entries' partial derivatives. The mesh damping ratio enters through
$c_m = 2\zeta_m\sqrt{\bar k_m m_e}$ (docs/gear-mesh.md#time-varying-mesh-stiffness) with $\bar k_m$ and
$m_e = I_1I_2/(I_1r_{b2}^2 + I_2r_{b1}^2)$ of the nominal model (the same $I_k$ as the build:
the rigid rotation inertia of each shaft's condensed mass), held constant.

`sensitivities` differentiates the metrics of :func:`jaxgear.summarize` with respect to such
parameters by reverse mode (`jax.jacrev`, one backward pass per metric) or forward mode
(`jax.jacfwd`, one tangent per parameter), through the diffrax solve. *Elasticities*
$E = (p/f)\,\partial f/\partial p$ are dimensionless and rank parameters across units.

**Adjoint (measured on the AGB case, 0.22 s, 9 600 steps, quiet 2-core CPU; benchmarks/).**
Reverse mode uses diffrax's `RecursiveCheckpointAdjoint` with one checkpoint per step
(`gradient_settings`: a forward probe counts the steps `N`; `max_steps = checkpoints` = the next
power of two above `1.25 N + 64`), so that no step is recomputed more than once. With the
default solver (`jaxgear.solve.UnrolledTsit5`) and the run-time mesh force
(`jaxgear.gear.runtime.RuntimeMesh`) the gradient of one metric w.r.t. 26 parameters costs
3.75× the forward solve (benchmarks/README.md; 7.0× before those two changes; with the mesh
force in run-time form, diffrax's default `checkpoints=None`, which recomputes O(log N) times,
measured 4.8× and `diffrax.Tsit5`, whose loop over stages is itself checkpointed, 6.6×).
`diffrax.BacksolveAdjoint` also works (the reduced system is passed to diffrax as `args`): the
continuous adjoint, in memory independent of the step count, equal to the default's gradient to
the integration error (2e-3 for a DTE-fluctuation gradient at rtol 1e-5). Forward mode (`diffrax.ForwardMode`) costs ~2.5× the forward
solve per tangent and grows about linearly with the number of tangents (the tangents of the
dense reduced matrices are carried through every step), so `mode="auto"` picks it only when
there are fewer parameters than metrics. `benchmarks/gradient.py` re-measures these.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import geometry as _geo
from .gearbox import Gearbox
from .maneuver import AbstractManeuver, LevelFlight
from .metrics import model_bearing_names, model_summary_names, summarize
from .solve import simulate
from .units import G0

__all__ = [
    "Sensitivities",
    "envelope_sensitivities",
    "get_parameters",
    "gradient_settings",
    "metric_function",
    "parameter_names",
    "sensitivities",
    "set_parameters",
]

_BEARING_GROUPS = {
    "radial": (0, 1),
    "axial": (2,),
    "tilt": (3, 4),
    "torsion": (5,),
}
_BEARING_RE = re.compile(r"^bearing([1-9][0-9]*)\.([kc])_(radial|axial|tilt|torsion)$")
_BEARING_NAMED_RE = re.compile(r"^bearing_(.+)\.([kc])_(radial|axial|tilt|torsion)$")
_SUB_RE = re.compile(r"^([^.\[\]]+)\.(disk_mass|disk_Id|disk_Ip|density_scale)"
                     r"(?:\[([0-9]+)\])?$")
_TE_RE = re.compile(r"^mesh\.te_amplitude([1-9][0-9]*)?$")
_MESH_RE = re.compile(r"^mesh_(.+)\.(damping_ratio|te_amplitude([1-9][0-9]*)?)$")
_MODEL_SCALARS = ("input_torque", "load_stiffness", "modal_damping_ratio")


# ------------------------------------------------------------------------------- parameters


class _Param(eqx.Module):
    """Getter and setter of one named scalar parameter (internal)."""

    name: str = eqx.field(static=True)
    get: Callable = eqx.field(static=True)
    set: Callable = eqx.field(static=True)
    geo: tuple | None = eqx.field(static=True, default=None)  # GeometryKey of a geometry parameter


def _shift(arr, idx, p):
    idx = np.asarray(idx)
    return arr.at[idx].add(p - arr[idx[0]])


def _rotation_inertia(sub) -> Float[Array, ""]:
    """Rigid rotation inertia about the shaft axis: the summed θz block of the condensed mass."""
    i = np.arange(5, 6 * len(sub.node_names), 6)
    return jnp.sum(sub.M[np.ix_(i, i)])


def _shaft_indices(model) -> dict[str, int]:
    """Substructure index of each shaft name `{shaft}` of the parameter names: `driving`,
    `driven` (and `casing`) for a two-shaft model; a gear train's shaft names (its
    `model.case.shafts`, in order) and `casing`."""
    shafts = getattr(model.case, "shafts", None) if model.mesh_names else None
    names = ("driving", "driven") if shafts is None else tuple(s.name for s in shafts)
    out = {n: i for i, n in enumerate(names)}
    if len(model.substructures) > len(names):
        out["casing"] = len(names)
    return out


def _substructure_of(model, dof: int) -> int:
    """The substructure that holds global DOF `dof`."""
    return max(i for i, o in enumerate(model.offsets) if o <= dof)


def _mesh_element(model, k: int):
    """Mesh `k` (0 = the first, `model.mesh`) as stored in the model (its own `omega1`
    leaf is not read for k > 0; `Gearbox.meshes`)."""
    return model.mesh if k == 0 else model.extra_meshes[k - 1]


def _zeta_factor(model, k: int = 0) -> Float[Array, ""]:
    r"""$2\sqrt{\bar k_m m_e}$ of mesh `k` of the nominal model, N·s/m per unit damping ratio
    (constant), with the rotation inertias of the mesh's two shafts."""
    el = _mesh_element(model, k)
    g = el.mesh.geometry
    dofs = model.meshes_dofs[k]
    I1 = _rotation_inertia(model.substructures[_substructure_of(model, dofs[0])])
    I2 = _rotation_inertia(model.substructures[_substructure_of(model, dofs[6])])
    m_e = I1 * I2 / (I1 * g.rb2**2 + I2 * g.rb1**2)
    k_mean = el.mesh.stiffness.mean(jnp.zeros(()))
    return jax.lax.stop_gradient(2.0 * jnp.sqrt(k_mean * m_e))


def _has_diagonal(bearing, field: str) -> bool:
    """Whether `bearing` has a 6-vector field `field` (`k`, `c`: LinearBearing's diagonals)."""
    names = {f.name for f in dataclasses.fields(bearing)}
    return field in names and jnp.shape(getattr(bearing, field)) == (6,)


def _parse(name: str | Callable, model, maneuver) -> _Param:
    if callable(name) and not isinstance(name, str):
        name = _geo.selector_name(model, name)
    if not isinstance(name, str):
        raise ValueError(
            f"sensitivity parameter {name!r} must be a string such as 'bearing1.k_radial' "
            "(see jaxgear.sensitivity)"
        )
    m = _BEARING_NAMED_RE.match(name)
    if m:
        bnames = [b.name for b in model.bearings]
        if m.group(1) not in bnames:
            raise ValueError(f"sensitivity parameter {name!r}: no bearing named {m.group(1)!r}; "
                             f"the bearings are {bnames}")
        p = _parse(f"bearing{bnames.index(m.group(1)) + 1}.{m.group(2)}_{m.group(3)}",
                   model, maneuver)
        return _Param(name, p.get, p.set)
    m = _BEARING_RE.match(name)
    if m:
        i = int(m.group(1))
        if not 1 <= i <= len(model.bearings):
            raise ValueError(f"sensitivity parameter {name!r}: bearing number {i} must be in "
                             f"1..{len(model.bearings)}")
        field, idx = m.group(2), _BEARING_GROUPS[m.group(3)]
        b = model.bearings[i - 1]
        if not _has_diagonal(b, field):
            raise ValueError(f"sensitivity parameter {name!r}: bearing {i} ({b.name!r}, "
                             f"{type(b).__name__}) has no diagonal {field!r} of 6 entries")
        if field == "c" and m.group(3) == "torsion":
            raise ValueError(f"sensitivity parameter {name!r}: bearings have no torsional "
                             "damping (θz is free); use k_torsion or another damping")

        def where(mo, i=i, field=field):
            return getattr(mo.bearings[i - 1], field)

        return _Param(
            name,
            lambda mo, ma: where(mo)[idx[0]],
            lambda mo, ma, p: (eqx.tree_at(where, mo, _shift(where(mo), idx, p)), ma),
        )
    m = _SUB_RE.match(name)
    shafts = _shaft_indices(model)
    if m and m.group(1) not in shafts:
        raise ValueError(f"sensitivity parameter {name!r}: no shaft {m.group(1)!r}; the "
                         f"substructures are {list(shafts)}")
    if m:
        s, field, j = shafts[m.group(1)], m.group(2), m.group(3)
        sub = model.substructures[s]

        def where(mo, s=s, field=field):
            return getattr(mo.substructures[s], field)

        if field == "density_scale":
            if j is not None:
                raise ValueError(f"sensitivity parameter {name!r}: density_scale takes no index")
            return _Param(name, lambda mo, ma: where(mo),
                          lambda mo, ma, p: (eqx.tree_at(where, mo, jnp.asarray(p)), ma))
        n_disks = getattr(sub, field).shape[0]
        if j is None and n_disks != 1:
            raise ValueError(
                f"sensitivity parameter {name!r}: substructure {m.group(1)!r} has {n_disks} "
                f"disks; name one as '{m.group(1)}.{field}[j]' with j in 0..{n_disks - 1}"
            )
        j = 0 if j is None else int(j)
        if j >= n_disks:
            raise ValueError(f"sensitivity parameter {name!r}: disk index {j} must be in "
                             f"0..{n_disks - 1}")
        return _Param(
            name,
            lambda mo, ma: where(mo)[j],
            lambda mo, ma, p: (eqx.tree_at(where, mo, where(mo).at[j].set(p)), ma),
        )
    if name == "overload":
        if not isinstance(maneuver, LevelFlight):
            raise ValueError(f"sensitivity parameter 'overload' needs a LevelFlight maneuver, "
                             f"got {type(maneuver).__name__}")
        return _Param(name, lambda mo, ma: ma.accel,
                      lambda mo, ma, p: (mo, eqx.tree_at(lambda x: x.accel, ma, jnp.asarray(p))))
    if name == "mesh.damping_ratio":
        factor = _zeta_factor(model)

        def where_c(mo):
            return mo.mesh.mesh.c_m

        return _Param(name, lambda mo, ma: where_c(mo) / factor,
                      lambda mo, ma, p: (eqx.tree_at(where_c, mo, p * factor), ma))
    m = _MESH_RE.match(name)
    if m and model.mesh_names:
        if m.group(1) not in model.mesh_names:
            raise ValueError(f"sensitivity parameter {name!r}: no mesh {m.group(1)!r}; the "
                             f"meshes are {list(model.mesh_names)}")
        return _mesh_param(name, model, model.mesh_names.index(m.group(1)), m.group(2),
                           m.group(3))
    m = _TE_RE.match(name)
    if m:
        amp = model.mesh.mesh.error.amplitudes
        n_h = amp.shape[0]

        def where_a(mo):
            return mo.mesh.mesh.error.amplitudes

        if m.group(1) is None:
            if n_h == 0:
                raise ValueError(f"sensitivity parameter {name!r}: the model has no TE harmonics")
            a1 = amp[0]
            if not isinstance(a1, jax.core.Tracer) and float(a1) == 0.0:
                raise ValueError(f"sensitivity parameter {name!r}: the first TE amplitude is 0 m, "
                                 "so the harmonics cannot be scaled with it; use "
                                 "'mesh.te_amplitude2' etc.")
            return _Param(name, lambda mo, ma: where_a(mo)[0],
                          lambda mo, ma, p: (eqx.tree_at(where_a, mo,
                                                         where_a(mo) * (p / where_a(mo)[0])), ma))
        k = int(m.group(1))
        if k > n_h:
            raise ValueError(f"sensitivity parameter {name!r}: harmonic {k} must be in 1..{n_h}")
        return _Param(name, lambda mo, ma: where_a(mo)[k - 1],
                      lambda mo, ma, p: (eqx.tree_at(where_a, mo, where_a(mo).at[k - 1].set(p)),
                                         ma))
    if name == "input_torque":
        # stored once as the power (the torque is P/Ω): set the power that gives torque p
        return _Param(name, lambda mo, ma: mo.input_torque,
                      lambda mo, ma, p: (eqx.tree_at(lambda x: x.power, mo,
                                                     jnp.asarray(p) * mo.speed), ma))
    if name in _MODEL_SCALARS:
        def where_s(mo, name=name):
            return getattr(mo, name)

        return _Param(name, lambda mo, ma: where_s(mo),
                      lambda mo, ma, p: (eqx.tree_at(where_s, mo, jnp.asarray(p)), ma))
    if _geo.is_geometry_name(name):
        key = _geo.geometry_keys(model, name)
        if not isinstance(model.basis, jax.core.Tracer):
            _geo.basis_selection(model)  # cached for the traced calls that follow
        return _Param(name, lambda mo, ma, key=key: jnp.asarray(_geo.nominal_value(mo, key)),
                      lambda mo, ma, p, key=key: (_geo.with_geometry(mo, {key: p}), ma), geo=key)
    raise ValueError(
        f"unknown sensitivity parameter {name!r}; expected e.g. 'bearing1.k_radial', "
        "'bearing3.c_tilt', 'driving.disk_mass', 'driven.density_scale', 'overload', "
        "'mesh.damping_ratio', 'mesh.te_amplitude' (see jaxgear.sensitivity)"
    )


def _mesh_param(name: str, model, k: int, what: str, harmonic: str | None) -> _Param:
    """`mesh_<name>.damping_ratio`, `.te_amplitude`, `.te_amplitude{j}` of mesh `k` of a gear
    train (as `mesh.damping_ratio` etc. of its first mesh)."""
    if k == 0:
        def where(mo):
            return mo.mesh.mesh
    else:
        def where(mo):
            return mo.extra_meshes[k - 1].mesh
    if what == "damping_ratio":
        factor = _zeta_factor(model, k)
        return _Param(name, lambda mo, ma: where(mo).c_m / factor,
                      lambda mo, ma, p: (eqx.tree_at(lambda x: where(x).c_m, mo, p * factor), ma))
    n_h = where(model).error.amplitudes.shape[0]

    def where_a(mo):
        return where(mo).error.amplitudes

    if harmonic is None:
        if n_h == 0:
            raise ValueError(f"sensitivity parameter {name!r}: the mesh has no TE harmonics")
        a1 = where_a(model)[0]
        if not isinstance(a1, jax.core.Tracer) and float(a1) == 0.0:
            raise ValueError(f"sensitivity parameter {name!r}: the first TE amplitude is 0 m, "
                             "so the harmonics cannot be scaled with it")
        return _Param(name, lambda mo, ma: where_a(mo)[0],
                      lambda mo, ma, p: (eqx.tree_at(where_a, mo,
                                                     where_a(mo) * (p / where_a(mo)[0])), ma))
    j = int(harmonic)
    if j > n_h:
        raise ValueError(f"sensitivity parameter {name!r}: harmonic {j} must be in 1..{n_h}")
    return _Param(name, lambda mo, ma: where_a(mo)[j - 1],
                  lambda mo, ma, p: (eqx.tree_at(where_a, mo, where_a(mo).at[j - 1].set(p)), ma))


def parameter_names(model: Gearbox, maneuver: AbstractManeuver | None = None) -> tuple[str, ...]:
    """Every parameter name `wrt` accepts for `model` (and `maneuver`), in a fixed order."""
    names = []
    for i, b in enumerate(model.bearings, start=1):
        names += [f"bearing{i}.{f}_{g}" for f in "kc" for g in _BEARING_GROUPS
                  if not (f == "c" and g == "torsion") and _has_diagonal(b, f)]
    for shaft, s in _shaft_indices(model).items():
        sub = model.substructures[s]
        n = sub.disk_mass.shape[0]
        for field in ("disk_mass", "disk_Id", "disk_Ip"):
            names += [f"{shaft}.{field}"] if n == 1 else [f"{shaft}.{field}[{j}]" for j in range(n)]
        names.append(f"{shaft}.density_scale")
    if isinstance(maneuver, LevelFlight):
        names.append("overload")
    names.append("mesh.damping_ratio")
    n_h = model.mesh.mesh.error.amplitudes.shape[0]
    names += ["mesh.te_amplitude"] * (n_h > 0) + [f"mesh.te_amplitude{k}" for k in range(1, n_h + 1)]
    for k, mn in enumerate(model.mesh_names):  # a gear train: every mesh by name
        names.append(f"mesh_{mn}.damping_ratio")
        n_k = _mesh_element(model, k).mesh.error.amplitudes.shape[0]
        names += ([f"mesh_{mn}.te_amplitude"] * (n_k > 0)
                  + [f"mesh_{mn}.te_amplitude{j}" for j in range(1, n_k + 1)])
    names += list(_MODEL_SCALARS)
    if model.case is not None:
        names += list(_geo.geometry_names(model))
    return tuple(names)


def resolve_parameters(wrt: str | Sequence[str | Callable], model: Gearbox,
                       maneuver: AbstractManeuver) -> tuple[_Param, ...]:
    """The parameters named by `wrt` (one name or several), each with its get/set functions.

    Raises `ValueError` naming an unknown or repeated parameter.
    """
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    if not wrt:
        raise ValueError("sensitivities: wrt=() must name at least one parameter")
    params = tuple(_parse(n, model, maneuver) for n in wrt)
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ValueError(f"sensitivities: wrt={names} names a parameter twice")
    keys = [p.geo for p in params if p.geo is not None]
    if len(set(keys)) != len(keys):
        raise ValueError(f"sensitivities: wrt={names} names one axial position twice (a node "
                         "and the disk at its position, or a bearing and its node, move together)")
    return params


def _apply(params, model, maneuver, values: dict):
    """Set the named parameters: the stored ones first, then every geometry parameter in one
    rebuild of the shafts (module docstring)."""
    geo = {}
    for p in params:
        if p.geo is None:
            model, maneuver = p.set(model, maneuver, values[p.name])
        else:
            geo[p.geo] = jnp.asarray(values[p.name], dtype=float)
    if geo:
        model = _geo.with_geometry(model, geo)
    return model, maneuver


def get_parameters(model: Gearbox, maneuver: AbstractManeuver, wrt: Sequence[str | Callable]) -> dict[str, Array]:
    """Current values of the parameters `wrt` (SI, see the table above), as a dict of scalars."""
    return {p.name: jnp.asarray(p.get(model, maneuver)) for p in resolve_parameters(wrt, model, maneuver)}


def set_parameters(model: Gearbox, maneuver: AbstractManeuver,
                   values: dict) -> tuple[Gearbox, AbstractManeuver]:
    """`(model, maneuver)` with the named parameters set to `values` (dict name → scalar, SI).

    Pure and differentiable in `values` (`eqx.tree_at`); parameters not named keep their value.
    """
    params = resolve_parameters(tuple(values), model, maneuver)
    vals = {p.name: jnp.asarray(v, dtype=float) for p, v in zip(params, values.values())}
    geo = {p.geo: vals[p.name] for p in params if p.geo is not None}
    if geo and not any(isinstance(v, jax.core.Tracer) for v in geo.values()):
        bad = _geo.problems(model, geo)
        if bad:
            raise ValueError(f"set_parameters: impossible geometry: {bad[0]}")
    return _apply(params, model, maneuver, vals)


def _check_metrics(metrics, model) -> tuple[str, ...]:
    metrics = (metrics,) if isinstance(metrics, str) else tuple(metrics)
    if not metrics:
        raise ValueError("sensitivities: metrics=() must name at least one summary metric")
    known = model_summary_names(model)
    for k in metrics:
        if k not in known:
            raise ValueError(f"sensitivities: unknown metric {k!r}; expected one of "
                             "jaxgear.metrics.model_summary_names(model) (e.g. "
                             "'bearing1_radial_mean', 'dte_std')")
    return metrics


def metric_function(
    model, maneuver: AbstractManeuver, metrics: Sequence[str], wrt: Sequence[str | Callable], **settings
) -> Callable[[dict], Float[Array, " metrics"]]:
    """`f(values) -> metrics`: the summary metrics as a function of the named parameters.

    **Arguments:**

    - `model`, `maneuver`: the nominal point.
    - `metrics`: summary metric names (`jaxgear.SUMMARY_NAMES`).
    - `wrt`: parameter names (module docstring).
    - `settings`: keyword settings of :func:`jaxgear.simulate` (`duration`, `adjoint`, ...).

    **Returns:** a pure function of a dict `{name: scalar}` returning the metrics stacked in
    the order of `metrics`, shape `(len(metrics),)` (SI units of each metric).
    """
    metrics = _check_metrics(metrics, model)
    params = resolve_parameters(wrt, model, maneuver)
    bnames = model_bearing_names(model)

    def f(values: dict) -> Float[Array, " metrics"]:
        mo, ma = _apply(params, model, maneuver, values)
        out = summarize(simulate(mo, ma, **settings), bearing_names=bnames)
        return jnp.stack([out[k] for k in metrics])

    return f


def gradient_settings(num_steps: int) -> dict:
    """`simulate` settings for reverse mode with one checkpoint per solver step.

    `max_steps = checkpoints` = the next power of two ≥ `1.25 num_steps + 64` (a power of two
    so that nearby step counts share one compiled program).

    **Arguments:**

    - `num_steps`: solver steps of the forward solve (`Response.num_steps`).

    **Returns:** `{"max_steps": n, "adjoint": diffrax.RecursiveCheckpointAdjoint(n)}`.
    """
    n = 2 ** math.ceil(math.log2(1.25 * int(num_steps) + 64))
    return {"max_steps": n, "adjoint": dfx.RecursiveCheckpointAdjoint(checkpoints=n)}


# ------------------------------------------------------------------------------ the result


class Sensitivities(eqx.Module):
    r"""Labelled derivatives of metrics with respect to parameters.

    **Fields** (`...` = optional leading batch axes, e.g. the overload envelope):

    - `metrics`: metric names, length `M`; `parameters`: parameter names, length `P`.
    - `values`: the metrics at the nominal point, SI, shape `(..., M)`.
    - `parameter_values`: the parameters at the nominal point, SI, shape `(..., P)`.
    - `jacobian`: $\partial f_i/\partial p_j$ in SI units, shape `(..., M, P)`.
    - `overload_g`: the overloads of an envelope study, g, shape `(n,)`, or None.
    """

    metrics: tuple[str, ...] = eqx.field(static=True)
    parameters: tuple[str, ...] = eqx.field(static=True)
    values: Float[Array, "*batch M"]
    parameter_values: Float[Array, "*batch P"]
    jacobian: Float[Array, "*batch M P"]
    overload_g: Float[Array, " n"] | None = None

    def elasticities(self) -> Float[Array, "*batch M P"]:
        r"""Dimensionless elasticities $E_{ij} = (p_j/f_i)\,\partial f_i/\partial p_j$.

        A 1 % change of $p_j$ changes $f_i$ by about $E_{ij}$ %. Zero where $f_i = 0$.
        """
        f = self.values[..., :, None]
        p = self.parameter_values[..., None, :]
        safe = jnp.where(f == 0.0, 1.0, f)
        return jnp.where(f == 0.0, 0.0, p * self.jacobian / safe)

    def __getitem__(self, metric: str) -> dict[str, Array]:
        """`{parameter: ∂metric/∂parameter}` for one metric (arrays with the batch axes)."""
        if metric not in self.metrics:
            raise ValueError(f"Sensitivities: no metric {metric!r}; have {self.metrics}")
        i = self.metrics.index(metric)
        return {p: self.jacobian[..., i, j] for j, p in enumerate(self.parameters)}

    def as_dict(self, *, elasticity: bool = False) -> dict[str, dict[str, Array]]:
        """`{metric: {parameter: value}}` of derivatives (or elasticities)."""
        J = self.elasticities() if elasticity else self.jacobian
        return {m: {p: J[..., i, j] for j, p in enumerate(self.parameters)}
                for i, m in enumerate(self.metrics)}

    def table(self, *, elasticity: bool = True, fmt: str = "{:+.3g}") -> str:
        """A Markdown table, metrics as rows and parameters as columns.

        For an envelope study each cell is the value at the overload of the largest magnitude
        (worst case) of that entry, written `value (@ g)`.
        """
        J = np.asarray(self.elasticities() if elasticity else self.jacobian)
        head = "| metric | " + " | ".join(self.parameters) + " |"
        lines = [head, "|" + "---|" * (len(self.parameters) + 1)]
        for i, m in enumerate(self.metrics):
            cells = []
            for j in range(len(self.parameters)):
                x = J[..., i, j]
                if x.ndim == 0:
                    cells.append(fmt.format(float(x)))
                else:
                    k = int(np.argmax(np.abs(x.reshape(-1))))
                    cell = fmt.format(float(x.reshape(-1)[k]))
                    if self.overload_g is not None and x.ndim == 1:
                        cell += f" (@{float(self.overload_g[k]):+.0f} g)"
                    cells.append(cell)
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def to_xarray(self):
        """An `xarray.Dataset` with `jacobian`, `elasticity`, `value`, `parameter_value`."""
        import xarray as xr

        batch = ("overload_g",) if self.jacobian.ndim == 3 else ()
        coords = {"metric": list(self.metrics), "parameter": list(self.parameters)}
        if batch:
            coords["overload_g"] = np.asarray(self.overload_g)
        return xr.Dataset(
            {
                "jacobian": (batch + ("metric", "parameter"), np.asarray(self.jacobian)),
                "elasticity": (batch + ("metric", "parameter"), np.asarray(self.elasticities())),
                "value": (batch + ("metric",), np.asarray(self.values)),
                "parameter_value": (batch + ("parameter",), np.asarray(self.parameter_values)),
            },
            coords=coords,
            attrs={"description": "d metric / d parameter in SI units; elasticity = "
                                  "(p/f) df/dp (dimensionless)"},
        )


# ------------------------------------------------------------------------------ the drivers


def _jacobian_fn(f, mode: str):
    if mode == "reverse":
        return jax.jacrev(f)
    if mode == "forward":
        return jax.jacfwd(f)
    raise ValueError(f"sensitivities: mode={mode!r} must be 'reverse', 'forward' or 'auto'")


def _resolve_mode(mode: str, n_metrics: int, n_params: int) -> str:
    if mode == "auto":
        # reverse costs ~ one backward pass per metric, forward one tangent per parameter
        return "forward" if n_params < n_metrics else "reverse"
    if mode not in ("reverse", "forward"):
        raise ValueError(f"sensitivities: mode={mode!r} must be 'reverse', 'forward' or 'auto'")
    return mode


def _ad_settings(mode: str, probe_steps, settings: dict) -> dict:
    settings = dict(settings)
    if mode == "forward":
        settings.setdefault("adjoint", dfx.ForwardMode())
    elif "adjoint" not in settings:
        settings.update(gradient_settings(int(probe_steps)))
    return settings


def sensitivities(
    model: Gearbox,
    maneuver: AbstractManeuver,
    *,
    metrics: Sequence[str],
    wrt: Sequence[str | Callable],
    mode: str = "auto",
    **settings,
) -> Sensitivities:
    r"""Derivatives of summary metrics with respect to named parameters at one maneuver.

    $$J_{ij} = \frac{\partial f_i}{\partial p_j},\qquad f = \mathrm{summarize}(\mathrm{simulate}(
      \mathrm{model}(p), \mathrm{maneuver}(p)))$$

    through the diffrax solve (exact for the reduced model: the Ritz basis is held fixed,
    docs/equations.md). One forward probe solve gives the metric values and the step count that
    sizes the reverse-mode checkpoints (module docstring).

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox`.
    - `maneuver`: a maneuver (`LevelFlight` for the `"overload"` parameter).
    - `metrics`: summary metric names, e.g. `["bearing1_radial_mean", "dte_std"]`.
    - `wrt`: parameter names, e.g. `["bearing1.k_radial", "driving.disk_mass", "overload"]`.
    - `mode`: `"reverse"` (`jax.jacrev`), `"forward"` (`jax.jacfwd`, `diffrax.ForwardMode`) or
      `"auto"` (forward when there are fewer parameters than metrics).
    - `settings`: `duration`, `transient`, `sample_rate`, `adjoint`, `max_steps`, ... of
      :func:`jaxgear.simulate`.

    **Returns:** a :class:`Sensitivities` (`jacobian` shape `(M, P)`).
    """
    metrics = _check_metrics(metrics, model)
    params = resolve_parameters(wrt, model, maneuver)
    names = tuple(p.name for p in params)
    mode = _resolve_mode(mode, len(metrics), len(names))
    p0 = {p.name: jnp.asarray(p.get(model, maneuver), dtype=float) for p in params}
    values, steps = _probe(model, maneuver, metrics, settings)
    ad = _ad_settings(mode, int(steps), settings)
    J = _jacobian(model, maneuver, p0, metrics, names, mode, ad)
    return Sensitivities(metrics=metrics, parameters=names, values=values,
                         parameter_values=jnp.stack([p0[n] for n in names]), jacobian=J)


@eqx.filter_jit
def _jacobian(model, maneuver, p0, metrics, names, mode, settings):
    f = metric_function(model, maneuver, metrics, names, **settings)
    jac = _jacobian_fn(f, mode)(p0)
    return jnp.stack([jac[n] for n in names], axis=-1)


@eqx.filter_jit
def _probe_jit(model, maneuver, metrics, settings):
    res = simulate(model, maneuver, **settings)
    out = summarize(res, bearing_names=model_bearing_names(model))
    return jnp.stack([out[k] for k in metrics]), res.num_steps


def _probe(model, maneuver, metrics, settings):
    fwd = {k: v for k, v in settings.items() if k not in ("adjoint",)}
    return _probe_jit(model, maneuver, metrics, fwd)


def envelope_sensitivities(
    model: Gearbox,
    accel_g: Float[ArrayLike, " n"] | Sequence[float],
    *,
    metrics: Sequence[str],
    wrt: Sequence[str | Callable],
    mode: str = "auto",
    gravity: float = G0,
    **settings,
) -> Sensitivities:
    """:func:`sensitivities` across a level-flight overload envelope, vmapped (one program).

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox`.
    - `accel_g`: overloads along body x, g, shape `(n,)`.
    - `metrics`, `wrt`, `mode`, `settings`: as for :func:`sensitivities` (`"overload"` is the
      derivative per m/s² of overload).
    - `gravity`: magnitude of gravity, m/s².

    **Returns:** a :class:`Sensitivities` with a leading overload axis (`jacobian` `(n, M, P)`,
    `overload_g` set).
    """
    accel_g = jnp.atleast_1d(jnp.asarray(accel_g, dtype=float))
    if accel_g.ndim != 1:
        raise ValueError(f"envelope_sensitivities: accel_g must be 1-D, got shape {accel_g.shape}")
    metrics = _check_metrics(metrics, model)
    nominal = LevelFlight(accel_g[0] * G0, gravity=gravity)
    params = resolve_parameters(wrt, model, nominal)
    names = tuple(p.name for p in params)
    mode = _resolve_mode(mode, len(metrics), len(names))
    fwd = {k: v for k, v in settings.items() if k != "adjoint"}
    values, steps = _probe_envelope(model, accel_g, gravity, metrics, fwd)
    ad = _ad_settings(mode, int(jnp.max(steps)), settings)
    J, pv = _envelope_jacobian(model, accel_g, gravity, metrics, names, mode, ad)
    return Sensitivities(metrics=metrics, parameters=names, values=values, parameter_values=pv,
                         jacobian=J, overload_g=accel_g)


@eqx.filter_jit
def _envelope_jacobian(model, accel_g, gravity, metrics, names, mode, settings):
    def one(a):
        man = LevelFlight(a * G0, gravity=gravity)
        params = resolve_parameters(names, model, man)
        p0 = {p.name: jnp.asarray(p.get(model, man), dtype=float) for p in params}
        f = metric_function(model, man, metrics, names, **settings)
        jac = _jacobian_fn(f, mode)(p0)
        return jnp.stack([jac[n] for n in names], axis=-1), jnp.stack([p0[n] for n in names])

    return jax.vmap(one)(accel_g)


@eqx.filter_jit
def _probe_envelope(model, accel_g, gravity, metrics, settings):
    def one(a):
        res = simulate(model, LevelFlight(a * G0, gravity=gravity), **settings)
        out = summarize(res, bearing_names=model_bearing_names(model))
        return jnp.stack([out[k] for k in metrics]), res.num_steps

    return jax.vmap(one)(accel_g)

