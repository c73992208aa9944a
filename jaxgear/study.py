r"""Chunked, resumable uncertainty studies in bounded memory (docs/scale-out.md).

`study(model, parameters, n=..., store=...)` samples the parameters (:mod:`jaxgear.sampling`),
then evaluates the cases chunk by chunk — each chunk one sharded, batched program
(:func:`jaxgear.sweep.sharded_map`) over every (case, maneuver) pair — and writes each chunk's
summary metrics (and, optionally, amplitude spectra) into a netCDF store as soon as it is done.
Only one chunk is ever in memory, so the memory does not grow with the number of cases.

**Parameters** are scalars named like :mod:`jaxgear.sensitivity`'s (`bearing1.k_radial`,
`mesh.te_amplitude1`, `mesh.damping_ratio`, `driving.disk_mass`, `overload`, ...) or by a
field path into the :class:`jaxgear.Gearbox` pytree (`mesh.mesh.backlash.b0`,
`mesh.mesh.error.phases[1]`, `mesh.mesh.error.runout1_phase`), SI units (a spec may give
`unit`). Each has a valid range (stiffnesses, masses, the density scale > 0; dampings, the
backlash, TE amplitudes ≥ 0; phases, the overload and the rest unbounded) and a distribution
whose support must lie inside it.

**The store** (netCDF4/HDF5 via h5netcdf) has the dimensions `case` (n), `maneuver` (k; with
the coordinate `overload_g` for level flight), `parameter`, `chunk` and, with spectra,
`frequency`; the variables `parameters` (case, parameter), one variable per metric (case,
maneuver), `status` (0 = not run, 1 = ok, 2 = failed), `solver_result` (the diffrax result
code), `chunk_done` (chunk), `<signal>_spectrum` (case, maneuver, frequency); the attributes
`study_fingerprint` (SHA-256 of the specification, the samples and the model's arrays) and
`study_spec` (JSON). Opening an existing store resumes it: finished chunks are skipped. A
store whose fingerprint differs is refused with a one-line error and left untouched; a spec
error is raised before anything is written. A case whose solve fails (result code) or gives
a non-finite metric is recorded as failed, with its parameters, and the others go on.

**Several processes** (`jax.distributed`): every process runs the same `study` call; each
computes its share of the chunks on its own devices and process 0 gathers them and writes the
store (docs/scale-out.md, "Several hosts").
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pathlib
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .maneuver import LevelFlight
from .metrics import (
    amplitude_spectrum,
    model_bearing_names,
    model_summary_names,
    summarize,
)
from .sampling import (
    Distribution,
    LogNormal,
    Normal,
    describe,
    sample,
    sensitivity_ranking,
)
from .sweep import device_mesh, gearbox_group_size, sharded_map
from .units import G0

if TYPE_CHECKING:
    from .gearbox import Gearbox

__all__ = [
    "SPECTRA",
    "FunctionModel",
    "StudyResult",
    "StudySpec",
    "as_float32",
    "model_metrics",
    "open_study",
    "parameter_range",
    "read_spec",
    "report",
    "study",
]

#: signals whose amplitude spectra a study can keep
SPECTRA = ("dte", "casing_accel_x", "mesh_force_normal")

_OK, _FAILED = 1, 2


class FunctionModel(eqx.Module):
    """A model given by a pure JAX function, for studies of closed-form (synthetic) models.

    `fn(values, overload_g)` takes a dict parameter name → scalar and the overload (g) and
    returns a dict metric name → scalar (and spectrum name → `(F,)` array for the names in
    `spectra`). A metric that is not finite marks the case as failed.

    **Fields:** `fn`, `parameters` (the names it accepts), `metrics` (names), `spectra`
    (names), `frequencies` (Hz, `(F,)`, with spectra), `ranges` (tuple of
    `(parameter, (low, high, low_open))`; unbounded otherwise), `name`.
    """

    fn: Callable = eqx.field(static=True)
    parameters: tuple[str, ...] = eqx.field(static=True)
    metrics: tuple[str, ...] = eqx.field(static=True)
    spectra: tuple[str, ...] = eqx.field(static=True, default=())
    frequencies: tuple[float, ...] = eqx.field(static=True, default=())
    ranges: tuple = eqx.field(static=True, default=())
    name: str = eqx.field(static=True, default="function")


# ------------------------------------------------------------------------------ parameters

_RANGES = (  # (regex on the name, low, high, low is open)
    (r"\.k_(radial|axial)$|(^|\.)load_stiffness$|\.density_scale$|\.disk_mass(\[\d+\])?$",
     0.0, math.inf, True),
    ((r"\.k_(tilt|torsion)$|\.c_\w+$|damping_ratio$|\.disk_I[dp](\[\d+\])?$"
     r"|^mesh\.te_amplitude\d*$|\.b0$|\.amplitudes\[\d+\]$|\.c_m$"), 0.0, math.inf, False),
)


def parameter_range(name: str) -> tuple[float, float, bool]:
    """The valid range `(low, high, low_is_open)` of a study parameter (module docstring)."""
    for pat, lo, hi, lo_open in _RANGES:
        if re.search(pat, name):
            return lo, hi, lo_open
    return -math.inf, math.inf, False


_PATH_TOKEN = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")


def _parse_path(path: str) -> list:
    toks = []
    for part in path.split("."):
        pos = 0
        m = _PATH_TOKEN.match(part, pos)
        if not m or m.group(1) is None:
            return []
        toks.append(m.group(1))
        pos = m.end()
        while pos < len(part):
            m = _PATH_TOKEN.match(part, pos)
            if not m or m.group(2) is None:
                return []
            toks.append(int(m.group(2)))
            pos = m.end()
    return toks


def _path_get(obj, toks):
    for t in toks:
        obj = obj[t] if isinstance(t, int) else getattr(obj, t)
    return obj


def _path_setter(model, name: str, where: str):
    """`(get, set)` of a Gearbox field path such as `mesh.mesh.error.phases[1]`, or None."""
    toks = _parse_path(name)
    if not toks:
        return None
    # split at the last attribute: the leaf array and an optional index into it
    idx = []
    while toks and isinstance(toks[-1], int):
        idx.insert(0, toks.pop())
    try:
        leaf = _path_get(model, toks)
    except (AttributeError, IndexError, TypeError, KeyError):
        return None
    if not eqx.is_array(leaf) or not jnp.issubdtype(leaf.dtype, jnp.floating):
        raise ValueError(f"{where}: {name!r} is not a floating-point array field of the model")
    if leaf.ndim != len(idx) or any(not 0 <= j < s for j, s in zip(idx, leaf.shape)):
        raise ValueError(f"{where}: {name!r} must name one scalar: the field has shape "
                         f"{tuple(leaf.shape)}, give {leaf.ndim} valid index(es)")
    ix = tuple(idx)

    def where_fn(m):
        return _path_get(m, toks)

    def set_(mo, ma, p):
        arr = where_fn(mo)
        new = arr.at[ix].set(p) if ix else jnp.asarray(p, dtype=arr.dtype)
        return eqx.tree_at(where_fn, mo, new), ma

    return (lambda mo, ma: where_fn(mo)[ix] if ix else where_fn(mo)), set_


def _setters(model, maneuver, names: Sequence[str], where: str) -> dict:
    """name → `(get, set)` for every parameter; one-line error for an unknown name."""
    from .sensitivity import get_parameters, set_parameters

    out = {}
    for name in names:
        if isinstance(model, FunctionModel):
            if name not in model.parameters:
                raise ValueError(f"{where}: unknown parameter {name!r}; the model has "
                                 f"{list(model.parameters)}")
            out[name] = None
            continue
        try:
            get_parameters(model, maneuver, [name])
        except ValueError as e:
            if not str(e).startswith("unknown sensitivity parameter"):
                raise ValueError(f"{where}: {e}") from None
            acc = _path_setter(model, name, where)
            if acc is None:
                raise ValueError(
                    f"{where}: unknown parameter {name!r}; expected a name such as "
                    "'bearing1.k_radial', 'mesh.te_amplitude1', 'mesh.damping_ratio' "
                    "(jaxgear.sensitivity) or a field path of the model such as "
                    "'mesh.mesh.backlash.b0' or 'mesh.mesh.error.phases[0]'"
                ) from None
            out[name] = acc
        else:
            out[name] = (
                lambda mo, ma, n=name: get_parameters(mo, ma, [n])[n],
                lambda mo, ma, p, n=name: set_parameters(mo, ma, {n: p}),
            )
    return out


def _check_support(name: str, dist: Distribution, rng: tuple, where: str) -> None:
    lo, hi, lo_open = rng
    s_lo, s_hi = dist.support()
    attains = not isinstance(dist, (LogNormal, Normal))  # open or infinite lower end
    bad_lo = s_lo < lo or (lo_open and s_lo <= lo and attains)
    if bad_lo or s_hi > hi:
        want = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ValueError(f"{where}: the {type(dist).__name__} support [{s_lo:g}, {s_hi:g}] of "
                         f"{name!r} leaves its valid range {want}")


# ----------------------------------------------------------------------------- evaluation


_LIFE_METRICS = ("L10h", "L10r", "contact_stress_max")  # jaxgear.life_metrics, per bearing
_LIFE_UNITS = {"L10h": "h", "L10r": "h", "contact_stress_max": "Pa"}


def model_metrics(model) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The summary metrics a study of the gearbox `model` keeps by default, and the life
    metrics it can keep on request.

    The default is every summary name of the model (:func:`jaxgear.metrics.model_summary_names`:
    for a gear train, the per-mesh `mesh_<name>_...` and the by-name `bearing_<name>_...`
    metrics too; for the four-bearing built-in cases, `jaxgear.SUMMARY_NAMES`). The life
    metrics of its rolling bearings (`bearing{i}_L10h`, `_L10r`, `_contact_stress_max`, and
    for a gear train `bearing_<name>_L10h`, ...; :func:`jaxgear.life_metrics`) are evaluated
    only when asked for.

    **Returns:** `(default, life)`, tuples of names.
    """
    from .gearbox import model_bearings
    from .rolling import RollingBearing

    names = model_bearing_names(model)
    life = []
    for i, b in enumerate(model_bearings(model), start=1):
        if isinstance(b, RollingBearing):
            life += [f"bearing{i}_{k}" for k in _LIFE_METRICS]
    for i, b in enumerate(model_bearings(model), start=1):
        if names and isinstance(b, RollingBearing):
            life += [f"bearing_{names[i - 1]}_{k}" for k in _LIFE_METRICS]
    return model_summary_names(model), tuple(life)


def _metric_units(name: str) -> str | None:
    """The unit of a study metric (`jaxgear.io.summary_units`; the life metrics'), or None."""
    from .io import summary_units

    try:
        return summary_units(name)
    except ValueError:
        pass
    for k, u in _LIFE_UNITS.items():
        if name.startswith("bearing") and name.endswith("_" + k):
            return u
    return None


def _gearbox_case(shared, group):
    model, setters_key, metrics, spectra, settings, bearing_names, life = shared
    values, man = group
    setters = dict(setters_key)

    def one(vals, m):
        mo, ma = model, m
        for name, (_, set_) in setters.items():
            mo, ma = set_(mo, ma, vals[name])
        from .solve import simulate

        res = simulate(mo, ma, throw=False, **dict(settings))
        # a gear train's by-name bearing metrics; the life metrics only when asked for
        summ = summarize(res, mo if life else None, bearing_names=bearing_names)
        out = {k: summ[k] for k in metrics}
        code = jnp.asarray(jax.tree_util.tree_leaves(res.result)[0])
        sig = {"dte": res.mesh["dte"], "casing_accel_x": res.accel_measurement[:, 0],
               "mesh_force_normal": res.mesh["force_normal"]}
        spec = {s: amplitude_spectrum(sig[s], 1.0)[1] for s in spectra}
        return out, spec, code

    return jax.vmap(one)(values, man)


def _function_case(shared, group):
    fmodel, metrics, spectra = shared
    values, man = group

    def one(vals, m):
        out = fmodel.fn(vals, m.accel / G0)
        return ({k: jnp.asarray(out[k], dtype=float) for k in metrics},
                {s: jnp.asarray(out[s], dtype=float) for s in spectra},
                jnp.asarray(0, dtype=jnp.int32))

    return jax.vmap(one)(values, man)


class _Setters(eqx.Module):
    """Hashable holder of the parameter setters (static)."""

    items: tuple = eqx.field(static=True)

    def __iter__(self):
        return iter(self.items)


def _model_fingerprint(model) -> str:
    h = hashlib.sha256()
    leaves = jax.tree_util.tree_leaves(eqx.filter(model, eqx.is_array))
    for x in leaves:
        a = np.asarray(x)
        h.update(str(a.shape).encode() + str(a.dtype).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(str(getattr(model, "name", type(model).__name__)).encode())
    return h.hexdigest()


# --------------------------------------------------------------------------------- results


@dataclasses.dataclass(frozen=True)
class StudyResult:
    """A study store read back (NumPy arrays; see the module docstring for the layout).

    **Fields:** `path`, `parameters` (name → `(n,)`), `metrics` (name → `(n, k)`), `status`
    `(n, k)` (1 ok, 2 failed, 0 not run), `solver_result` `(n, k)`, `maneuvers` (labels, `(k,)`;
    the overloads in g for level flight), `complete` (every chunk done), `spec` (dict).
    """

    path: str
    parameters: dict
    metrics: dict
    status: np.ndarray
    solver_result: np.ndarray
    maneuvers: np.ndarray
    complete: bool
    spec: dict

    @property
    def failed(self) -> np.ndarray:
        """Indices of the cases that failed for at least one maneuver."""
        return np.flatnonzero(np.any(self.status == _FAILED, axis=1))

    def statistics(self, metric: str, *, quantiles: Sequence[float] = (0.05, 0.5, 0.95)) -> list:
        """:func:`jaxgear.sampling.describe` of `metric` for each maneuver (ok cases only)."""
        v = self._metric(metric)
        return [describe(np.where(self.status[:, j] == _OK, v[:, j], np.nan), quantiles=quantiles)
                for j in range(v.shape[1])]

    def worst(self, metric: str, *, count: int = 5, largest: bool = True,
              maneuver: int | None = None) -> list[dict]:
        """The `count` cases with the largest (or smallest) `metric`, with their parameters.

        Over all maneuvers unless `maneuver` (an index) is given; each entry has `case`,
        `maneuver`, `value` and the parameter values.
        """
        v = np.where(self.status == _OK, self._metric(metric), np.nan)
        if maneuver is not None:
            v = np.where(np.arange(v.shape[1])[None, :] == maneuver, v, np.nan)
        flat = np.where(np.isfinite(v), v if largest else -v, -np.inf).reshape(-1)
        top = np.argsort(-flat, kind="stable")[: max(0, int(count))]
        out = []
        for t in top:
            if not np.isfinite(flat[t]):
                break
            i, j = divmod(int(t), v.shape[1])
            out.append({"case": i, "maneuver": float(self.maneuvers[j]), "value": float(v[i, j]),
                        **{k: float(p[i]) for k, p in self.parameters.items()}})
        return out

    def ranking(self, metric: str, *, maneuver: int = 0) -> list[dict]:
        """:func:`jaxgear.sampling.sensitivity_ranking` of `metric` at one maneuver."""
        y = np.where(self.status[:, maneuver] == _OK, self._metric(metric)[:, maneuver], np.nan)
        return sensitivity_ranking(self.parameters, y)

    def to_xarray(self):
        """The store as an `xarray.Dataset` (read lazily with the h5netcdf engine)."""
        import xarray as xr

        return xr.open_dataset(self.path, engine="h5netcdf")

    def _metric(self, metric: str) -> np.ndarray:
        if metric not in self.metrics:
            raise ValueError(f"study: unknown metric {metric!r}; this study has "
                             f"{sorted(self.metrics)}")
        return self.metrics[metric]


def open_study(path: str | os.PathLike) -> StudyResult:
    """Read a study store (complete or not) written by :func:`study`."""
    import h5netcdf

    path = str(path)
    with h5netcdf.File(path, "r") as f:
        if "study_fingerprint" not in f.attrs:
            raise ValueError(f"open_study: {path!r} is not a jaxgear study store "
                             "(no study_fingerprint attribute)")
        spec = json.loads(f.attrs["study_spec"])
        P = np.asarray(f.variables["parameters"][...])
        params = {k: P[:, j] for j, k in enumerate(spec["parameters"])}
        metrics = {k: np.asarray(f.variables[k][...]) for k in spec["metrics"]}
        return StudyResult(
            path=path, parameters=params, metrics=metrics,
            status=np.asarray(f.variables["status"][...]),
            solver_result=np.asarray(f.variables["solver_result"][...]),
            maneuvers=np.asarray(f.variables["maneuver"][...]),
            complete=bool(np.all(np.asarray(f.variables["chunk_done"][...]) == 1)), spec=spec)


# ----------------------------------------------------------------------------------- study


def _dist_spec(d: Distribution) -> dict:
    return {"distribution": type(d).__name__, **dataclasses.asdict(d)}


def study(
    model: Gearbox | FunctionModel,
    parameters: Mapping[str, Distribution],
    *,
    n: int,
    store: str | os.PathLike,
    overloads_g: Sequence[float] | Float[ArrayLike, " k"] = (0.0,),
    metrics: Sequence[str] | None = None,
    spectra: Sequence[str] = (),
    chunk_size: int = 64,
    method: str = "lhs",
    seed: int = 0,
    devices=None,
    group_size: int | None = None,
    progress: bool | Callable[[dict], None] = False,
    **settings,
) -> StudyResult | None:
    """Run (or resume) a sampled study of `model`, written chunk by chunk to `store`.

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox`, or a :class:`FunctionModel`.
    - `parameters`: parameter name (module docstring; SI) → :class:`jaxgear.sampling.Distribution`.
    - `n`: number of sampled cases.
    - `store`: path of the netCDF store (created, or resumed when it holds this study).
    - `overloads_g`: level-flight overloads along body x, g (each case runs at each; gravity on).
    - `metrics`: summary metrics kept (default every summary name of the model,
      :func:`model_metrics`: `jaxgear.SUMMARY_NAMES` for the four-bearing built-in cases,
      with a gear train's per-mesh and by-name per-bearing metrics; or the FunctionModel's).
      The life metrics of rolling bearings (`bearing{i}_L10h`, `bearing_<name>_L10h`, ...)
      are kept when named here.
    - `spectra`: signals whose one-sided amplitude spectra are kept per case (`SPECTRA`).
    - `chunk_size`: cases per chunk (the memory bound: one chunk of responses at a time).
    - `method`, `seed`: sampling (`"lhs"` or `"random"`; :func:`jaxgear.sampling.sample`).
    - `devices`, `group_size`: shard each chunk across devices (:func:`jaxgear.sweep`); with
      several processes (`jax.distributed.initialize`), this process's own devices (a count
      of `jax.local_devices()` or a list of them; default its first).
    - `progress`: `True` prints one line per chunk to stderr; a callable gets a dict
      (`chunk`, `chunks`, `cases_done`, `failed`, `seconds`) after each chunk.
    - `settings`: `duration`, `transient`, `sample_rate`, ... as for :func:`jaxgear.simulate`.

    **Several processes.** After `jax.distributed.initialize`, every process calls `study`
    with the same arguments: the chunks still to do are dealt round-robin to the processes,
    each computes its chunks on its own devices, and process 0 gathers them (a collective per
    round), writes the store and reports progress; resuming works as with one process.

    **Returns:** the :class:`StudyResult` of the store (None on processes other than 0 with
    several processes). **Raises:** `ValueError` (one line, naming the field) for a bad
    specification or a store of another study, before writing (on every process alike).
    """
    import h5netcdf

    where = "study"
    if isinstance(n, bool) or not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"study: n={n!r} must be an integer >= 1")
    if isinstance(chunk_size, bool) or not (isinstance(chunk_size, (int, np.integer))
                                            and chunk_size >= 1):
        raise ValueError(f"study: chunk_size={chunk_size!r} must be an integer >= 1")
    if not isinstance(parameters, Mapping) or not parameters:
        raise ValueError("study: parameters must map at least one parameter name to a "
                         "distribution")
    for name, d in parameters.items():
        if not isinstance(d, Distribution):
            raise ValueError(f"study: parameters[{name!r}] = {d!r} is not a "
                             "jaxgear.sampling distribution")
    og = np.atleast_1d(np.asarray(overloads_g, dtype=float))
    if og.ndim != 1 or og.size == 0 or not np.all(np.isfinite(og)):
        raise ValueError(f"study: overloads_g={overloads_g!r} must be a non-empty list of "
                         "finite overloads (g)")
    is_fn = isinstance(model, FunctionModel)
    if is_fn:
        default, life_names = model.metrics, ()
    else:
        default, life_names = model_metrics(model)
    avail = (*default, *life_names)
    metrics = tuple(default if metrics is None else metrics)
    unknown = [m for m in metrics if m not in avail]
    if unknown or not metrics:
        what = "the model" if is_fn else "the model's summary (model_metrics in jaxgear.study)"
        raise ValueError(f"study: metrics {unknown or '[]'} unknown; expected names of {what}")
    spectra = tuple(spectra)
    sp_avail = model.spectra if is_fn else SPECTRA
    bad = [s for s in spectra if s not in sp_avail]
    if bad:
        raise ValueError(f"study: spectra {bad} unknown; expected some of {list(sp_avail)}")
    if "overload" in parameters:
        raise ValueError("study: parameters['overload'] - the overload is given by overloads_g")
    if not is_fn:  # solver settings: names simulate takes, checked before the store exists
        import inspect

        from .solve import simulate

        allowed = [k for k, p in inspect.signature(simulate).parameters.items()
                   if p.kind is p.KEYWORD_ONLY and k not in ("throw", "progress",
                                                              "initial_state")]
        bad = sorted(set(settings) - set(allowed))
        if bad:
            raise ValueError(f"study: unknown solver setting(s) {bad}; expected some of "
                             f"{allowed}")
    man0 = LevelFlight(float(og[0]) * G0)
    setters = _setters(model, man0, list(parameters), where)
    if jax.process_count() > 1:
        devices = _process_devices(devices)
    device_mesh(devices, where="study: devices")  # more devices than exist: before writing
    if not is_fn:
        group_size = gearbox_group_size(devices, group_size)
    elif group_size is not None and (isinstance(group_size, bool) or not (
            isinstance(group_size, (int, np.integer)) and group_size >= 1)):
        raise ValueError(f"study: group_size={group_size!r} must be an integer >= 1")
    franges = dict(model.ranges) if is_fn else {}
    for name, d in parameters.items():
        rng = franges.get(name, (-math.inf, math.inf, False)) if is_fn else parameter_range(name)
        _check_support(name, d, rng, f"study: parameters[{name!r}]")

    names = list(parameters)
    samples = sample(parameters, int(n), method=method, seed=seed)
    P = np.stack([samples[k] for k in names], axis=1)
    n_chunks = math.ceil(n / chunk_size)
    if is_fn:
        freqs = np.asarray(model.frequencies, dtype=float)
    else:
        from .solve import sample_times

        s = model.settings
        ts = sample_times(model, settings.get("duration", s.duration),
                          settings.get("transient", s.transient),
                          settings.get("sample_rate", s.sample_rate))
        freqs = np.fft.rfftfreq(ts.size, ts[1] - ts[0])
    spec = {
        "parameters": names,
        "distributions": {k: _dist_spec(d) for k, d in parameters.items()},
        "n": int(n), "method": method, "seed": int(seed), "chunk_size": int(chunk_size),
        "overloads_g": og.tolist(), "metrics": list(metrics), "spectra": list(spectra),
        "settings": {k: repr(v) for k, v in sorted(settings.items())},
        "model": getattr(model, "name", type(model).__name__),
        "jax_enable_x64": bool(jax.config.jax_enable_x64),
    }
    h = hashlib.sha256(json.dumps(spec, sort_keys=True).encode())
    h.update(np.ascontiguousarray(P).tobytes())
    h.update((_model_fingerprint(model) if not is_fn else model.fn.__qualname__).encode())
    fingerprint = h.hexdigest()

    store = pathlib.Path(store)
    n_proc, pid = jax.process_count(), jax.process_index()
    # the store is read and written by process 0 only; its verdict and the finished chunks
    # are broadcast, so that every process skips the same chunks (and fails alike)
    problem, other, done = 0, None, np.zeros(n_chunks, dtype=np.int8)
    if pid == 0:
        problem, other = _open_store(store, fingerprint)
        if problem == 0 and other is None:
            _create_store(store, fingerprint, spec, P, og, metrics, spectra, freqs, n_chunks)
        if problem == 0:
            with h5netcdf.File(store, "r") as f:
                done = np.asarray(f.variables["chunk_done"][...], dtype=np.int8)
    if n_proc > 1:
        from jax.experimental import multihost_utils

        problem, done = (np.asarray(x) for x in multihost_utils.broadcast_one_to_all(
            (np.int32(problem), done)))
    if problem == 1:
        raise ValueError(f"study: store {str(store)!r} exists and is not a netCDF study store; "
                         "choose another path")
    if problem == 2:
        raise ValueError(f"study: store {str(store)!r} belongs to a different study "
                         f"(fingerprint {str(other)[:12] if pid == 0 else '(on process 0)'} != "
                         f"{fingerprint[:12]}); choose another path or delete it")

    # ---- evaluate the missing chunks: with several processes, each computes one chunk of
    # every round on its own devices, and process 0 gathers and writes them
    k = og.size
    mans = eqx.filter_vmap(lambda a: LevelFlight(a * G0))(jnp.asarray(og))
    if is_fn:
        fn, shared = _function_case, (model, metrics, spectra)
    else:
        setters_key = _Setters(tuple((nm, setters[nm]) for nm in names))
        fn = _gearbox_case
        shared = (model, setters_key, metrics, spectra, tuple(sorted(settings.items())),
                  model_bearing_names(model), any(m in life_names for m in metrics))

    def run_chunk(c):
        lo, hi = c * chunk_size, min(n, (c + 1) * chunk_size)
        idx = np.minimum(np.arange(lo, lo + chunk_size), hi - 1)  # pad: one shape, one compile
        vals = {nm: np.repeat(P[idx, j], k) for j, nm in enumerate(names)}
        batch_m = jax.tree_util.tree_map(
            lambda x: jnp.tile(x, (chunk_size,) + (1,) * (x.ndim - 1)) if eqx.is_array(x) else x,
            mans)
        key = np.tile(np.abs(og), chunk_size)
        return sharded_map(fn, ({nm: jnp.asarray(v) for nm, v in vals.items()}, batch_m),
                           shared=shared, devices=devices, group_size=group_size, sort_key=key)

    todo = [c for c in range(n_chunks) if not done[c]]
    t0 = time.perf_counter()
    for r in range(0, len(todo), n_proc):
        round_ = todo[r:r + n_proc]
        # a process without a chunk in the last round recomputes the round's last one (the
        # gather needs the same shapes everywhere; its copy is not written)
        res = run_chunk(round_[min(pid, len(round_) - 1)])
        if n_proc > 1:
            res = multihost_utils.process_allgather(res)  # leading axis: the process
        for j, c in enumerate(round_):
            one = jax.tree_util.tree_map(lambda x, j=j: x[j], res) if n_proc > 1 else res
            if pid == 0:
                info = _write_chunk(store, c, one, n, chunk_size, k, n_chunks, t0)
                if callable(progress):
                    progress(info)
                elif progress:
                    print(f"study: chunk {c + 1}/{n_chunks} written ({info['cases_done']}/{n} "
                          f"cases, {info['failed']} failed in this chunk, "
                          f"{info['seconds']:.1f} s)", file=sys.stderr, flush=True)
        del res
    if n_proc > 1:
        multihost_utils.sync_global_devices("jaxgear.study: store written")
        if pid != 0:
            return None
    return open_study(store)


def _process_devices(devices) -> list:
    """With several processes, a study's `devices` are this process's own: `None` (its first
    device), a count of `jax.local_devices()`, or a list or mesh of them."""
    local, pid = jax.local_devices(), jax.process_index()
    if devices is None:
        return local[:1]
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        if not 1 <= int(devices) <= len(local):
            raise ValueError(f"study: devices={int(devices)}: only {len(local)} device(s) exist "
                             f"on process {pid} (with several processes, devices counts each "
                             "process's own)")
        return local[: int(devices)]
    devs = (list(np.asarray(devices.devices).reshape(-1)) if isinstance(devices, jax.sharding.Mesh)
            else list(devices))
    foreign = [d for d in devs if getattr(d, "process_index", pid) != pid]
    if foreign:
        raise ValueError(f"study: devices: {foreign[0]} belongs to process "
                         f"{foreign[0].process_index}; with several processes each process runs "
                         "its chunks on its own devices (jax.local_devices())")
    return devs


def _open_store(store: pathlib.Path, fingerprint: str) -> tuple[int, str | None]:
    """`(problem, fingerprint found)`: problem 0 (none; None: no store yet), 1 (not a study
    store) or 2 (another study's store)."""
    import h5netcdf

    if not store.exists():
        return 0, None
    try:
        with h5netcdf.File(store, "r") as f:
            other = f.attrs.get("study_fingerprint")
    except OSError:
        return 1, None
    return (0 if other == fingerprint else 2), other


def _write_chunk(store, c, res, n, chunk_size, k, n_chunks, t0) -> dict:
    """Write chunk `c`'s `(metrics, spectra, codes)` into the store; returns the progress info."""
    import h5netcdf

    out, spec_out, code = res
    lo, hi = c * chunk_size, min(n, (c + 1) * chunk_size)
    m = hi - lo
    out = {nm: np.asarray(v).reshape(chunk_size, k)[:m] for nm, v in out.items()}
    spec_out = {nm: np.asarray(v).reshape(chunk_size, k, -1)[:m] for nm, v in spec_out.items()}
    code = np.asarray(code).reshape(chunk_size, k)[:m]
    finite = np.all(np.stack([np.isfinite(v) for v in out.values()]), axis=0)
    status = np.where((code == 0) & finite, _OK, _FAILED).astype(np.int8)
    with h5netcdf.File(store, "a") as f:
        for nm, v in out.items():
            f.variables[nm][lo:hi, :] = np.where(status == _OK, v, np.nan)
        for nm, v in spec_out.items():
            f.variables[f"{nm}_spectrum"][lo:hi, :, :] = v
        f.variables["status"][lo:hi, :] = status
        f.variables["solver_result"][lo:hi, :] = code.astype(np.int32)
        f.variables["chunk_done"][c] = 1
    return {"chunk": c + 1, "chunks": n_chunks, "cases_done": hi,
            "failed": int(np.sum(np.any(status == _FAILED, axis=1))),
            "seconds": time.perf_counter() - t0}


def _create_store(path, fingerprint, spec, P, og, metrics, spectra, freqs, n_chunks) -> None:
    """Create the full-size store (metrics NaN, status 0) atomically: write, then rename."""
    import h5netcdf

    from . import __version__

    n, k = P.shape[0], og.size
    tmp = path.with_name(path.name + ".tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5netcdf.File(tmp, "w") as f:
        f.dimensions = {"case": n, "maneuver": k, "parameter": P.shape[1], "chunk": n_chunks}
        if spectra:
            f.dimensions["frequency"] = freqs.size
        f.attrs["study_fingerprint"] = fingerprint
        f.attrs["study_spec"] = json.dumps(spec, sort_keys=True)
        f.attrs["jaxgear_version"] = __version__
        v = f.create_variable("case", ("case",), data=np.arange(n, dtype=np.int64))
        v = f.create_variable("maneuver", ("maneuver",), data=og)
        v.attrs["long_name"] = "level-flight overload along body x"
        v.attrs["units"] = "g"
        import h5py

        v = f.create_variable("parameter", ("parameter",), dtype=h5py.string_dtype())
        v[:] = np.asarray(spec["parameters"], dtype=object)
        v = f.create_variable("parameters", ("case", "parameter"), data=P)
        v.attrs["units"] = "SI"
        for nm in metrics:
            v = f.create_variable(nm, ("case", "maneuver"), dtype="f8", fillvalue=np.nan)
            v[...] = np.full((n, k), np.nan)
            unit = _metric_units(nm)
            if unit is not None:
                v.attrs["units"] = unit
        for nm in spectra:
            v = f.create_variable(f"{nm}_spectrum", ("case", "maneuver", "frequency"),
                                  dtype="f8", fillvalue=np.nan, chunks=(1, k, freqs.size))
        if spectra:
            f.create_variable("frequency", ("frequency",), data=freqs).attrs["units"] = "Hz"
        v = f.create_variable("status", ("case", "maneuver"), data=np.zeros((n, k), np.int8))
        v.attrs["flag_values"] = np.array([0, 1, 2], np.int8)
        v.attrs["flag_meanings"] = "not_run ok failed"
        f.create_variable("solver_result", ("case", "maneuver"), data=np.zeros((n, k), np.int32))
        f.create_variable("chunk_done", ("chunk",), data=np.zeros(n_chunks, np.int8))
    os.replace(tmp, path)


# ---------------------------------------------------------------------- TOML specification

_SPEC_KEYS = {"case", "mesh_size_mm", "overloads_g", "n", "chunk_size", "method", "seed",
              "store", "metrics", "spectra", "duration_s", "transient_s", "sample_rate_Hz",
              "group_size", "devices"}
_PARAM_KEYS = {"distribution", "unit", "low", "high", "mean", "std", "median", "sigma", "mode"}


@dataclasses.dataclass(frozen=True)
class StudySpec:
    """A study specification read from TOML by :func:`read_spec` (SI inside).

    **Fields:** `case` (a :class:`jaxgear.Case`, or a :class:`jaxgear.Train`), `parameters`
    (name → distribution, SI), `n`, `store` (path), `overloads_g`, `metrics` (or None), `spectra`, `chunk_size`,
    `method`, `seed`, `settings` (`duration`, `transient`, `sample_rate` given), `devices`,
    `group_size`, `source` (the spec file).
    """

    case: object
    parameters: dict
    n: int
    store: str
    overloads_g: tuple
    metrics: tuple | None
    spectra: tuple
    chunk_size: int
    method: str
    seed: int
    settings: dict
    devices: int | None
    group_size: int | None
    source: str

    def run(self, *, progress: bool | Callable = False,
            float32: bool = False) -> StudyResult | None:
        """Build the case's model and run (or resume) the study (:func:`study`).

        With `float32` the model is built in float64 (as `jaxgear.build` requires), then JAX
        is switched to float32 and the model cast (:func:`as_float32`; docs/scale-out.md).
        """
        from ._build import build

        model = build(self.case)
        if float32:
            model = as_float32(model)
        return study(model, self.parameters, n=self.n, store=self.store,
                     overloads_g=self.overloads_g, metrics=self.metrics, spectra=self.spectra,
                     chunk_size=self.chunk_size, method=self.method, seed=self.seed,
                     devices=self.devices, group_size=self.group_size, progress=progress,
                     **self.settings)


def as_float32(model):
    """Switch JAX to float32 and cast a built model's floating-point arrays to float32.

    For measuring the float32 error only (docs/scale-out.md: not safe for the dynamic
    metrics). `jaxgear.build` needs float64, so build first, then call this; it changes the
    process-wide `jax_enable_x64` setting.

    **Returns:** the model with float32 arrays (integer arrays cast to int32).
    """
    jax.config.update("jax_enable_x64", False)

    def cast(x):
        if not eqx.is_array(x):
            return x
        dt = jnp.float32 if jnp.issubdtype(x.dtype, jnp.floating) else (
            jnp.int32 if jnp.issubdtype(x.dtype, jnp.integer) else x.dtype)
        return jnp.asarray(np.asarray(x).astype(dt))

    return jax.tree_util.tree_map(cast, model)


def read_spec(path: str | os.PathLike) -> StudySpec:
    """Read and validate a study specification (TOML; layout in docs/scale-out.md).

    The `[study]` table names the case (a built-in case or gear train, `jaxgear.cases.TRAINS`,
    or a case or gear-train file, relative to the spec file), the overloads, `n`, `chunk_size`, `method`, `seed`, the `store` (relative to the
    spec file) and optional `metrics`, `spectra`, `mesh_size_mm`, `duration_s`,
    `transient_s`, `sample_rate_Hz`, `devices`, `group_size`; each `[parameters."NAME"]`
    table gives a `distribution` with its numbers and an optional `unit` (`um`, `mm`, `deg`,
    ... as in case files). Parameter names and ranges are checked when the study starts.

    **Raises:** `ValueError`, one line naming the file and the key.
    """
    import tomllib

    from . import cases as _cases
    from .case import CaseError
    from .casefile import UNITS
    from .sampling import distribution_from_dict

    path = pathlib.Path(path)
    src = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{src}: no such study specification") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{src}: not valid TOML ({e})") from None
    extra = set(data) - {"study", "parameters"}
    if extra:
        raise ValueError(f"{src}: unknown table(s) {sorted(extra)}; expected [study] and "
                         "[parameters.NAME]")
    st = data.get("study")
    if not isinstance(st, dict):
        raise ValueError(f"{src}: missing the [study] table")
    bad = set(st) - _SPEC_KEYS
    if bad:
        raise ValueError(f"{src}: unknown key(s) study.{min(bad)}; expected {sorted(_SPEC_KEYS)}")
    for key in ("case", "n", "store"):
        if key not in st:
            raise ValueError(f"{src}: study.{key} is required")
    name = st["case"]
    if not isinstance(name, str):
        raise ValueError(f"{src}: study.case = {name!r} must be a built-in case name or a file")
    try:
        if name in _cases.BUILTIN:
            case = _cases.get(name)
        elif name in _cases.TRAINS:  # a built-in gear train (docs/gear-trains.md)
            case = _cases.TRAINS[name]()
        elif (path.parent / name).is_file():
            case = _load_case_or_train(path.parent / name)
        else:
            raise FileNotFoundError(name)
    except FileNotFoundError:
        raise ValueError(f"{src}: study.case = {name!r} is neither a built-in case "
                         f"({sorted(_cases.BUILTIN) + sorted(_cases.TRAINS)}) nor a case "
                         "file") from None
    except CaseError as e:
        raise ValueError(f"{src}: study.case: {e}") from None
    if "mesh_size_mm" in st:
        ms = st["mesh_size_mm"]
        if not hasattr(case.casing, "mesh_size"):
            raise ValueError(f"{src}: study.mesh_size_mm: the case's casing has no mesh size")
        try:
            case = dataclasses.replace(case, casing=dataclasses.replace(
                case.casing, mesh_size=float(ms) * UNITS["mm"]))
        except (CaseError, TypeError, ValueError) as e:
            raise ValueError(f"{src}: study.mesh_size_mm = {ms!r}: {e}") from None

    def _int(key, default, lo=1):
        v = st.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"{src}: study.{key} = {v!r} must be an integer >= {lo}")
        return v

    settings = {}
    for key, arg in (("duration_s", "duration"), ("transient_s", "transient"),
                     ("sample_rate_Hz", "sample_rate")):
        if key in st:
            v = st[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0 or (v == 0 and key != "transient_s"):
                raise ValueError(f"{src}: study.{key} = {v!r} must be a positive number")
            settings[arg] = float(v)
    og = st.get("overloads_g", [0.0])
    if not isinstance(og, list) or not og or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in og):
        raise ValueError(f"{src}: study.overloads_g = {og!r} must be a non-empty list of numbers (g)")
    for key in ("metrics", "spectra"):
        v = st.get(key)
        if v is not None and not (isinstance(v, list) and all(isinstance(x, str) for x in v)):
            raise ValueError(f"{src}: study.{key} = {v!r} must be a list of names")
    method = st.get("method", "lhs")
    if method not in ("lhs", "random"):
        raise ValueError(f"{src}: study.method = {method!r}: expected 'lhs' or 'random'")
    store = st["store"]
    if not isinstance(store, str) or not store:
        raise ValueError(f"{src}: study.store = {store!r} must be a file name")
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ValueError(f"{src}: no [parameters.NAME] tables: a study needs at least one "
                         "uncertain parameter")
    dists = {}
    for pname, table in params.items():
        where = f"{src}: parameters.{pname!r}"
        if not isinstance(table, dict):
            raise ValueError(f"{where} must be a table with a distribution")
        bad = set(table) - _PARAM_KEYS
        if bad:
            raise ValueError(f"{where}: unknown key {min(bad)!r}; expected "
                             f"{sorted(_PARAM_KEYS)}")
        unit = table.get("unit")
        if unit is not None and unit not in UNITS:
            raise ValueError(f"{where}.unit = {unit!r}: expected one of {sorted(UNITS)}")
        d = distribution_from_dict({k: v for k, v in table.items() if k != "unit"}, where=where)
        dists[pname] = d.scaled(UNITS[unit]) if unit else d
    return StudySpec(
        case=case, parameters=dists, n=_int("n", None), store=str(path.parent / store),
        overloads_g=tuple(float(x) for x in og),
        metrics=None if st.get("metrics") is None else tuple(st["metrics"]),
        spectra=tuple(st.get("spectra") or ()), chunk_size=_int("chunk_size", 64),
        method=method, seed=_int("seed", 0, lo=0), settings=settings,
        devices=_int("devices", None), group_size=_int("group_size", None), source=src)


def _load_case_or_train(path: pathlib.Path):
    """A case file, or a gear-train file (one with `[[meshes]]`, docs/gear-trains.md)."""
    import tomllib

    from .casefile import load_case, load_train

    try:
        with open(path, "rb") as fh:
            is_train = "meshes" in tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        is_train = False  # load_case reports it
    return load_train(path) if is_train else load_case(path)


def report(result: StudyResult, metrics: Sequence[str], *, quantiles=(0.05, 0.5, 0.95),
           worst: int = 3) -> str:
    """A plain-text report: statistics per metric and maneuver, worst cases, rankings."""
    lines = []
    n_ok = int(np.sum(np.all(result.status == _OK, axis=1)))
    lines.append(f"{result.status.shape[0]} cases x {result.status.shape[1]} maneuvers, "
                 f"{n_ok} fully ok, {result.failed.size} failed"
                 + ("" if result.complete else " (INCOMPLETE: run again to resume)"))
    for m in metrics:
        lines.append(f"\n{m}:")
        qs = [f"q{100 * q:g}" for q in quantiles]
        lines.append("  " + "  ".join(h.rjust(11) for h in ["overload_g", "mean", "std", *qs]))
        for j, s in enumerate(result.statistics(m, quantiles=quantiles)):
            vals = [float(result.maneuvers[j]), s["mean"], s["std"], *(s[q] for q in qs)]
            lines.append("  " + "  ".join(f"{v:11.4g}" for v in vals))
        for w in result.worst(m, count=worst):
            ps = ", ".join(f"{k}={w[k]:.4g}" for k in result.parameters)
            lines.append(f"  worst: case {w['case']} at {w['maneuver']:g} g: {w['value']:.4g} ({ps})")
        for j in range(result.status.shape[1]):
            rk = result.ranking(m, maneuver=j)
            txt = ", ".join(f"{r['parameter']} {r['spearman']:+.2f}" for r in rk)
            lines.append(f"  rank correlation at {float(result.maneuvers[j]):g} g "
                         f"(R2 of linear fit {rk[0]['r2']:.2f}): {txt}")
    return "\n".join(lines)
