"""Results to files: responses and sweeps as labelled xarray Datasets (netCDF), summaries as CSV.

This is an edge module: it turns JAX arrays into NumPy, SI values stay SI, and every variable
carries its `units` and `long_name` attributes. The layout, every variable and the file
conventions are defined in docs/outputs.md:

- dimensions `overload_g` (cases; present for sweeps, and for single runs given an overload),
  `time` (s), `frequency` (Hz, one-sided amplitude spectra over the whole-period window),
  `bearing` (labelled with the case's bearing names, `bearing_number` 1..4 beside them),
  `component` (`x`, `y`, `z`, `radial` of a bearing force) and `axis` (`x`, `y`, `z`);
- time histories: `input_displacement`, `input_rotation`, `output_displacement`,
  `output_rotation` (power input / output nodes), `casing_acceleration` (measurement node,
  relative to the body frame), `bearing_load`, `bearing_load_angle` (atan2(F_y, F_x), deg),
  `bearing_moment`, and `mesh_<name>` for every mesh output of :class:`jaxgear.Response`;
- spectra: `<name>_spectrum` (dimension `frequency` instead of `time`) for every time history
  except the bearing load angle;
- the summary metrics (`jaxgear.SUMMARY_NAMES`, then the life metrics `bearing{i}_L10h`,
  `bearing{i}_L10r` and `bearing{i}_contact_stress_max` of every rolling-element bearing when
  the model is given), one value per case, `solver_result` and `num_steps`;
- attributes: `jaxgear_version`, `case_name`, `case_toml` (the full case file text, for
  provenance, when the case is given), `bearing_names`, `f_mesh`, `f_shaft1`, `f_shaft2` (Hz),
  `conventions`, `created`.

`summary.csv` has a header row of names (`overload_g`, then `jaxgear.SUMMARY_NAMES`, then the
life metrics of the rolling bearings if the summary has them), a second row of units (life in
`h`, contact stress in `Pa`), then one row per case.
"""

from __future__ import annotations

import csv
import datetime
import math
import os
import pathlib
import re
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .metrics import amplitude_spectrum, sample_rate_of

__all__ = [
    "MANIFEST",
    "MESH_UNITS",
    "RESULTS_NC",
    "SUMMARY_CSV",
    "SUMMARY_QUANTITIES",
    "bearing_names",
    "default_compilation_cache_dir",
    "enable_compilation_cache",
    "read_summary_csv",
    "response_to_xarray",
    "summary_csv_units",
    "summary_description",
    "summary_label",
    "summary_rows",
    "summary_units",
    "sweep_to_xarray",
    "write_results",
    "write_summary_csv",
]

SUMMARY_CSV = "summary.csv"
RESULTS_NC = "results.nc"

#: units of the `Response.mesh` outputs (SI)
MESH_UNITS: dict[str, str] = {
    "stiffness": "N/m",
    "dte": "m",
    "ste": "m",
    "backlash": "m",
    "deflection": "m",
    "force_normal": "N",
    "force_tangential": "N",
    "force_radial": "N",
    "force_axial": "N",
    "center_distance_offset": "m",
    "contact_stress": "Pa",
    "contact_length": "m",
}

_LONG_NAMES = {
    "input_displacement": "displacement of the power input node (driving shaft), body frame",
    "input_rotation": "rotation of the power input node (driving shaft), body frame",
    "output_displacement": "displacement of the power output node (driven shaft), body frame",
    "output_rotation": "rotation of the power output node (driven shaft), body frame",
    "casing_acceleration": "acceleration of the casing measurement node relative to the body frame",
    "bearing_load": "force transmitted by each bearing (shaft on casing), body frame",
    "bearing_load_angle": "angle atan2(F_y, F_x) of the bearing radial force, body frame",
    "bearing_moment": "moment transmitted by each bearing (shaft on casing), body frame",
    "mesh_stiffness": "time-varying mesh stiffness k_m (docs/gear-mesh.md)",
    "mesh_dte": "dynamic transmission error δ = Vᵀq: relative displacement of the two flanks "
    "along the flank normal, > 0 closing the drive-flank gap. It includes the static TE and "
    "the backlash offset: in drive-flank contact δ = e + b + Δ_m (docs/outputs.md)",
    "mesh_ste": "static (unloaded, geometric) transmission error e(t) on the flank normal",
    "mesh_backlash": "backlash half gap b(t) on the flank normal: nominal + runout + centre-"
    "distance change",
    "mesh_deflection": "mesh deflection Δ_m: the elastic tooth-pair deflection that carries the "
    "load, the smoothed dead zone of δ − e with half width b (δ − e − b in drive-flank "
    "contact, 0 inside the gap, δ − e + b in back-flank contact); F_n = k_m Δ_m + c_m dΔ_m/dt",
    "mesh_force_normal": "normal mesh force F_n on the flank normal (> 0 drive flank)",
    "mesh_force_tangential": "tangential mesh force F_T = F_n cos α_wn cos β_w",
    "mesh_force_radial": "radial mesh force F_r = F_n sin α_wn (along the line of centres)",
    "mesh_force_axial": "axial mesh force F_a = F_n cos α_wn sin β_w",
    "mesh_center_distance_offset": "operating centre-distance offset Δa(t) = a_w(t) − a_w",
    "mesh_contact_stress": "Hertzian contact stress σ_H at the pitch point (0 out of contact)",
    "mesh_contact_length": "total length of the contact lines",
}


#: the quantities behind the summary names (base name -> description), docs/outputs.md
SUMMARY_QUANTITIES: dict[str, str] = {
    "center_distance_offset": "operating centre-distance offset Δa (a_w(t) − a_w, along the "
    "line of centres)",
    "mesh_stiffness": "time-varying mesh stiffness k_m",
    "dte": "dynamic transmission error δ = Vᵀq, the relative displacement of the flanks along "
    "the flank normal (in drive-flank contact δ = e + b + Δ_m: it includes the backlash half "
    "gap b)",
    "backlash": "backlash half gap b (nominal, runout and centre-distance terms)",
    "mesh_force_normal": "normal mesh force F_n (on the flank normal, > 0 on the drive flank)",
    "mesh_force_tangential": "tangential mesh force F_T (transverse, along the pitch tangent)",
    "mesh_force_radial": "radial mesh force F_r (along the line of centres)",
    "mesh_force_axial": "axial mesh force F_a (along the shafts, signed with the helix angle)",
    "contact_stress": "Hertzian contact stress σ_H at the pitch point",
    "input_disp_x": "x displacement of the power input node (driving shaft)",
    "output_disp_x": "x displacement of the power output node (driven shaft)",
    "casing_accel_x": "x acceleration of the casing measurement node relative to the body frame",
}

_STATS = {
    "mean": "time mean",
    "rms": "RMS (plain, sqrt of the mean square)",
    "std": "standard deviation about the mean",
    "p2p": "peak-to-peak (max − min)",
    "fm_amp": "amplitude of the line at f_m",
    "2fm_amp": "amplitude of the line at 2 f_m",
    "3fm_amp": "amplitude of the line at 3 f_m",
}

_BEARING_BASE = re.compile(r"bearing([1-9][0-9]*)(?:_(?:x|y|z|radial))?")

_BEARING_COMPONENTS = {"x": "x load", "y": "y load", "z": "axial (z) load",
                       "radial": "radial load (resultant of x and y)"}

_LIFE = re.compile(r"bearing([1-9][0-9]*)_(L10h|L10r|contact_stress_max)")

#: the life metrics of a rolling bearing (`jaxgear.life_metrics`): unit, definition, label
_LIFE_METRICS = {
    "L10h": ("h", ("ISO 281 basic rating life L10h in hours, 10^6 (C/P_m)^p / (60 n), from "
                   "the mean dynamic equivalent load P_m = (mean P^p)^(1/p) over the window "
                   "(P = X F_r + Y F_a, smoothed e switch)"), "L10h"),
    "L10r": ("h", ("life in hours from the element loads of the internal load distribution "
                   "(ISO/TS 16281 style, normalised to ISO 281 at its reference "
                   "distribution), 1/L averaged over the window"), "L10r"),
    "contact_stress_max": ("Pa", ("largest Hertz contact pressure of any rolling element's "
                                  "inner-ring contact over the window"), "max. contact stress"),
}


def _split_summary_name(name: str) -> tuple[str, str]:
    for stat in sorted(_STATS, key=len, reverse=True):
        if name.endswith("_" + stat):
            return name[: -len(stat) - 1], stat
    if name.endswith("_angle_deg"):
        return name[: -len("_angle_deg")], "angle_deg"
    raise ValueError(f"unknown summary metric name {name!r}")


def _per_mesh_metric(name: str) -> tuple[str, str] | None:
    """(mesh name, mesh metric) of a gear train's per-mesh summary name
    `mesh_<mesh>_<metric without mesh_>` (docs/gear-trains.md#outputs), else None."""
    from .metrics import MESH_METRIC_NAMES

    for n in MESH_METRIC_NAMES:
        tail = "_" + n.removeprefix("mesh_")
        if name.startswith("mesh_") and name.endswith(tail) and len(name) > 5 + len(tail):
            return name[5: -len(tail)], n
    return None


def _named_bearing(base: str, stat: str) -> tuple[str, str] | None:
    """(bearing name, component or '') of the base of a gear train's by-name bearing metric
    `bearing_<name>_<component>_<stat>` / `bearing_<name>_angle_deg`, else None."""
    if not base.startswith("bearing_") or len(base) <= len("bearing_"):
        return None
    rest = base[len("bearing_"):]
    if stat == "angle_deg":
        return rest, ""
    for comp in _BEARING_COMPONENTS:
        if rest.endswith("_" + comp) and len(rest) > len(comp) + 1:
            return rest[: -len(comp) - 1], comp
    return None


def summary_units(name: str) -> str:
    """The SI unit of the summary metric `name` (one of `jaxgear.SUMMARY_NAMES`, or a gear
    train's per-mesh name)."""
    if (pm := _per_mesh_metric(name)) is not None:
        return summary_units(pm[1])
    if (lm := _LIFE.fullmatch(name)) is not None:
        return _LIFE_METRICS[lm.group(2)][0]
    try:
        base, stat = _split_summary_name(name)
    except ValueError:
        raise ValueError(f"summary_units: unknown summary metric name {name!r}") from None
    if stat == "angle_deg":
        return "deg"
    if base.startswith(("bearing", "mesh_force")):
        return "N"
    if base == "mesh_stiffness":
        return "N/m"
    if base == "contact_stress":
        return "Pa"
    if base == "casing_accel_x":
        return "m/s^2"
    if base in ("center_distance_offset", "dte", "backlash", "input_disp_x", "output_disp_x"):
        return "m"
    raise ValueError(f"summary_units: unknown summary metric name {name!r}")


def summary_description(name: str, bearing_names: Sequence[str] | None = None) -> str:
    """A one-line definition of the summary metric `name` (with the case's bearing names).

    **Arguments:**

    - `name`: one of `jaxgear.SUMMARY_NAMES`.
    - `bearing_names`: the case's bearing names in bearing order (`Case.bearings[i].name`).

    **Returns:** e.g. "time mean of the radial load (resultant of x and y) of bearing 1 (B1)".
    """
    if (pm := _per_mesh_metric(name)) is not None:
        return f"{summary_description(pm[1])}, mesh {pm[0]}"
    if (lm := _LIFE.fullmatch(name)) is not None:
        i = int(lm.group(1))
        who = f"bearing {i}" + (f" ({bearing_names[i - 1]})" if bearing_names else "")
        return f"{_LIFE_METRICS[lm.group(2)][1]}, {who} (a rolling-element bearing)"
    base, stat = _split_summary_name(name)
    if (nb := _named_bearing(base, stat)) is not None:
        who = f"bearing {nb[0]}"
        if stat == "angle_deg":
            return (f"angle of the mean radial load of {who}, atan2(mean F_y, mean F_x), "
                    "body frame")
        return f"{_STATS[stat]} of the {_BEARING_COMPONENTS[nb[1]]} of {who} (shaft on casing)"
    if (m := _BEARING_BASE.fullmatch(base)) is not None:
        i = int(m.group(1))
        who = f"bearing {i}" + (f" ({bearing_names[i - 1]})" if bearing_names else "")
        if stat == "angle_deg":
            return (f"angle of the mean radial load of {who}, atan2(mean F_y, mean F_x), "
                    "body frame")
        comp = base.split("_", 1)[1]
        return f"{_STATS[stat]} of the {_BEARING_COMPONENTS[comp]} of {who} (shaft on casing)"
    if base not in SUMMARY_QUANTITIES:
        raise ValueError(f"unknown summary metric name {name!r}")
    return f"{_STATS[stat]} of the {SUMMARY_QUANTITIES[base]}"


def summary_label(name: str) -> str:
    """A short axis label for the summary metric `name`, e.g. "DTE, std about the mean"."""
    if (pm := _per_mesh_metric(name)) is not None:
        return f"{summary_label(pm[1])} ({pm[0]})"
    if (lm := _LIFE.fullmatch(name)) is not None:
        return f"bearing {lm.group(1)} {_LIFE_METRICS[lm.group(2)][2]}"
    base, stat = _split_summary_name(name)
    short = {"center_distance_offset": "centre-distance offset Δa",
             "mesh_stiffness": "mesh stiffness k_m", "dte": "DTE δ", "backlash": "backlash b",
             "mesh_force_normal": "normal mesh force F_n",
             "mesh_force_tangential": "tangential mesh force F_T",
             "mesh_force_radial": "radial mesh force F_r",
             "mesh_force_axial": "axial mesh force F_a", "contact_stress": "contact stress σ_H",
             "input_disp_x": "input node x displacement",
             "output_disp_x": "output node x displacement",
             "casing_accel_x": "casing x acceleration"}
    st = {"mean": "mean", "rms": "RMS", "std": "std about the mean", "p2p": "peak-to-peak",
          "fm_amp": "at f_m", "2fm_amp": "at 2 f_m", "3fm_amp": "at 3 f_m",
          "angle_deg": "angle"}[stat]
    if (nb := _named_bearing(base, stat)) is not None:
        if stat == "angle_deg":
            return f"bearing {nb[0]} mean radial load angle"
        return f"bearing {nb[0]} {nb[1]} load, {st}"
    if (m := _BEARING_BASE.fullmatch(base)) is not None:
        if stat == "angle_deg":
            return f"bearing {m.group(1)} mean radial load angle"
        comp = base.split("_", 1)[1]
        return f"bearing {m.group(1)} {comp} load, {st}"
    return f"{short[base]}, {st}"


def _np(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _var(dims, data, units: str, name: str):
    attrs = {"units": units}
    if name in _LONG_NAMES:
        attrs["long_name"] = _LONG_NAMES[name]
    return (dims, data, attrs)


def _result_codes(result) -> np.ndarray:
    import jax  # the item's integer code is its one pytree leaf (no private attribute)

    return np.asarray(jax.tree_util.tree_leaves(result)[0]).astype(np.int64)


def _result_messages(result) -> str:
    """`"code: message"` of every code present in `result` (one case or a batch), from
    `jaxgear.RESULTS` (public equinox API: an item's message is `RESULTS[item]`)."""
    import jax

    from .results import RESULTS

    codes = _result_codes(result).reshape(-1)
    out = []
    for code in np.unique(codes):
        i = int(np.flatnonzero(codes == code)[0])
        item = jax.tree_util.tree_map(lambda v, i=i: np.asarray(np.asarray(v).reshape(-1)[i]), result)
        try:
            text = RESULTS[item]
        except ValueError:  # an item of diffrax's (parent) enumeration
            text = RESULTS[RESULTS.promote(item)]
        out.append(f"{int(code)}: {' '.join(text.split()) or 'successful'}")
    return "; ".join(out)


def _histories(res, batched: bool) -> dict[str, tuple[tuple[str, ...], np.ndarray, str]]:
    """The time-history variables of a (possibly batched) Response: name -> (dims, data, units)."""
    from .bearing import bearing_load_components

    lead = ("overload_g",) if batched else ()
    out: dict[str, tuple[tuple[str, ...], np.ndarray, str]] = {}
    for node, arr in (("input", res.input_disp), ("output", res.output_disp)):
        a = _np(arr)
        out[f"{node}_displacement"] = (lead + ("time", "axis"), a[..., 0:3], "m")
        out[f"{node}_rotation"] = (lead + ("time", "axis"), a[..., 3:6], "rad")
    out["casing_acceleration"] = (lead + ("time", "axis"), _np(res.accel_measurement)[..., 0:3],
                                  "m/s^2")
    loads = res.bearing_loads
    comp = bearing_load_components(loads)
    force = np.stack([_np(comp[c]) for c in ("x", "y", "z", "radial")], axis=-1)
    out["bearing_load"] = (lead + ("time", "bearing", "component"), force, "N")
    out["bearing_load_angle"] = (lead + ("time", "bearing"), np.rad2deg(_np(comp["angle"])), "deg")
    out["bearing_moment"] = (lead + ("time", "bearing", "axis"), _np(loads)[..., 3:6], "N m")
    names = tuple(getattr(res, "mesh_names", ()))
    for k in sorted(res.mesh):
        if names:  # a gear train: every mesh along the `mesh` dimension, first mesh first
            arr = np.stack([_np(m[k]) for m in (res.mesh, *(res.extra_meshes or ()))], axis=-1)
            out[f"mesh_{k}"] = (lead + ("time", "mesh"), arr, MESH_UNITS.get(k, ""))
        else:
            out[f"mesh_{k}"] = (lead + ("time",), _np(res.mesh[k]), MESH_UNITS.get(k, ""))
    return out


def _case_attrs(case) -> dict[str, Any]:
    if case is None:
        return {}
    from .casefile import case_to_toml, train_to_toml
    from .train import Train

    if isinstance(case, Train):  # a gear train: its train file text
        return {"case_name": case.name, "case_toml": train_to_toml(case)}
    return {"case_name": case.name, "case_toml": case_to_toml(case)}


def _base_attrs(res, case, title: str) -> dict[str, Any]:
    from . import __version__

    attrs: dict[str, Any] = {
        "title": title,
        "jaxgear_version": __version__,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "conventions": "SI units (angles in deg where the name or units say so); body frame "
        "x flight direction, y up, z along the shafts; overload_g is the level-flight overload "
        "along body x on top of gravity (0 g = 1 g level flight) (docs/conventions.md); "
        "bearing numbers 1, 2 driving shaft input / non-input end, 3, 4 driven shaft "
        "non-output / output end; summary conventions *_mean, *_rms (plain), *_std (about "
        "the mean) (docs/outputs.md)",
        "bearing_names": "; ".join(f"bearing{i} = {n}" for i, n in
                                   enumerate(bearing_names(case), 1)),
    }
    if res is not None:
        attrs.update(f_mesh=float(res.f_mesh), f_shaft1=float(res.f_shaft1),
                     f_shaft2=float(res.f_shaft2))
    attrs.update(_case_attrs(case))
    if "case_name" not in attrs:
        attrs["case_name"] = ""
    return attrs


def bearing_names(case=None) -> list[str]:
    """The bearing names in bearing order: the case's `Bearing.name`s, else bearing1..bearing4."""
    if case is None:
        return [f"bearing{i}" for i in range(1, 5)]
    return [b.name for b in case.bearings]


def _dataset(res, summary: Mapping | None, overload_g, batched: bool, case, title: str):
    import xarray as xr

    data_vars: dict[str, Any] = {}
    coords: dict[str, Any] = {}
    if res is not None:
        ts = _np(res.ts)
        ts1 = ts[0] if batched else ts
        hist = _histories(res, batched)
        sample_rate = sample_rate_of(ts1) if ts1.shape[0] > 1 else 1.0
        freq = None
        for name, (dims, arr, units) in hist.items():
            data_vars[name] = _var(dims, arr, units, name)
            if name == "bearing_load_angle":
                continue
            t_ax = dims.index("time")
            freq, amp = amplitude_spectrum(arr, sample_rate, axis=t_ax)
            sdims = tuple("frequency" if d == "time" else d for d in dims)
            data_vars[f"{name}_spectrum"] = (sdims, amp, {
                "units": units,
                "long_name": f"one-sided amplitude spectrum of {name} (whole-period window)"})
        coords["time"] = ("time", ts1, {"units": "s", "long_name": "time"})
        coords["frequency"] = ("frequency", freq, {"units": "Hz", "long_name": "frequency"})
        coords["bearing"] = ("bearing", np.array(bearing_names(case)), {
            "long_name": "bearing name (from the case)"})
        if getattr(res, "mesh_names", ()):
            coords["mesh"] = ("mesh", np.array(res.mesh_names), {
                "long_name": "mesh name (from the gear train); summary names mesh_<name>_*"})
        coords["bearing_number"] = ("bearing", np.arange(1, len(bearing_names(case)) + 1), {
            "units": "1", "long_name": "bearing number i of the summary names bearing{i}_* "
            "(1, 2: driving shaft input / non-input end; 3, 4: driven shaft non-output / "
            "output end)"})
        coords["component"] = ("component", np.array(["x", "y", "z", "radial"]),
                               {"long_name": "bearing force component"})
        coords["axis"] = ("axis", np.array(["x", "y", "z"]), {"long_name": "body-frame axis"})
        codes = _result_codes(res.result)
        data_vars["solver_result"] = (("overload_g",) if batched else (), codes, {
            "units": "1", "long_name": "jaxgear result code (0 = successful)",
            "messages": _result_messages(res.result)})
        data_vars["num_steps"] = (("overload_g",) if batched else (),
                                  np.asarray(res.num_steps).astype(np.int64),
                                  {"units": "1", "long_name": "solver steps"})
    if summary is not None:
        for name, v in summary.items():
            v = _np(v)
            data_vars[name] = (("overload_g",) if batched else (), v, {
                "units": summary_units(name),
                "long_name": summary_description(name, bearing_names(case))})
    if batched:
        coords["overload_g"] = ("overload_g", _np(overload_g), {
            "units": "g", "long_name": "level-flight overload along body x, in g (G0 = 9.80665 m/s^2)"})
    ds = xr.Dataset(data_vars=data_vars, coords=coords,
                    attrs=_base_attrs(res, case, title))
    return ds


def response_to_xarray(res, *, case=None, overload_g: float | None = None, model=None,
                       summary: Mapping | None = None):
    """One simulation as an `xarray.Dataset` (layout in the module docstring).

    **Arguments:**

    - `res`: a :class:`jaxgear.Response` (not batched).
    - `case`: the :class:`jaxgear.Case` it came from (name and TOML text go in the attributes).
    - `overload_g`: if given, the level-flight overload of the run (g); the Dataset then has a
      length-1 `overload_g` dimension, the same layout as a sweep's.
    - `model`: the :class:`jaxgear.Gearbox` of `res` (optional): with it the summary holds the
      life metrics of its rolling-element bearings (`jaxgear.summarize(res, model)`).
    - `summary`: the summary of `res` if already computed (`jaxgear.summarize(res, model)`);
      default: computed here.

    **Returns:** an `xarray.Dataset`, SI units in each variable's `units` attribute (lives in
    `h`), with the summary metrics of :func:`jaxgear.summarize` included.
    """
    from .metrics import summarize

    if _np(res.ts).ndim != 1:
        raise ValueError(f"response_to_xarray: res.ts has shape {_np(res.ts).shape}; a batched "
                         "Response belongs to a Sweep (use sweep_to_xarray)")
    if summary is None:
        summary = summarize(res, model)
    summary = {k: _np(v) for k, v in summary.items()}
    ds = _dataset(res, summary, None, False, case, "jaxgear simulation")
    if overload_g is not None:
        ds = ds.expand_dims(overload_g=[float(overload_g)])
        ds["overload_g"].attrs.update(units="g", long_name="level-flight overload along body x, "
                                      "in g (G0 = 9.80665 m/s^2)")
        ds = ds.transpose("overload_g", ...)
    return ds


def sweep_to_xarray(sweep, *, case=None):
    """A :class:`jaxgear.Sweep` as an `xarray.Dataset` with the leading dimension `overload_g`.

    Holds the summary metrics per case and, if the sweep kept its responses, the time histories
    and spectra of every case (layout in the module docstring). For a parameter sweep the swept
    values are in the coordinate `parameter` (along `overload_g`).
    """
    ds = _dataset(sweep.responses, sweep.summary, sweep.overload_g, True, case, "jaxgear sweep")
    if getattr(sweep, "parameter", None) is not None:
        p = _np(sweep.parameter)
        if p.ndim == 1:
            ds = ds.assign_coords(parameter=("overload_g", p, {
                "long_name": sweep.parameter_name or "parameter"}))
    return ds


def summary_rows(summary: Mapping, overload_g) -> list[dict[str, float]]:
    """Rows for :func:`write_summary_csv` from a summary dict (scalars or `(n,)` arrays).

    The columns are :func:`jaxgear.summary_names` of the summary's bearings and meshes, then
    the life metrics of its rolling bearings where it has them
    (:func:`jaxgear.metrics.life_names_of`; `jaxgear.summarize(res, model)` gives them).
    """
    from .metrics import (
        bearing_names_of,
        life_names_of,
        mesh_names_of,
        n_bearings_of,
        summary_names,
    )

    og = np.atleast_1d(_np(overload_g))
    names = summary_names(max(n_bearings_of(summary), 1), mesh_names=mesh_names_of(summary),
                          bearing_names=bearing_names_of(summary)) + life_names_of(summary)
    missing = [n for n in names if n not in summary]
    if missing:
        raise ValueError(f"summary_rows: summary lacks the metrics {missing}")
    cols = {n: np.atleast_1d(_np(summary[n])) for n in names}
    for n, v in cols.items():
        if v.shape != og.shape:
            raise ValueError(f"summary_rows: metric {n!r} has shape {v.shape}, overload_g {og.shape}")
    return [{"overload_g": float(og[i]), **{n: float(cols[n][i]) for n in names}}
            for i in range(og.shape[0])]


def write_summary_csv(path: str | os.PathLike, rows: Iterable[Mapping[str, float]]) -> None:
    """Write `summary.csv`: a header row, a units row, then one row per case.

    The header is `overload_g` then exactly `jaxgear.summary_names(n)` for the rows' n bearings
    (`jaxgear.SUMMARY_NAMES` for four), then the rows' life metrics of rolling bearings
    (`bearing{i}_L10h`, `bearing{i}_L10r`, `bearing{i}_contact_stress_max`) if they have them;
    the second row holds the unit of each column (`g`, then the units from
    :func:`summary_units`: SI, lives in `h`). Values are written
    with full (round-trip) precision. Read it back with :func:`read_summary_csv`, or with
    pandas as `pd.read_csv(path, skiprows=[1])`.

    A row with a missing or an unknown column, or a non-finite value, raises `ValueError`
    (nothing is written): a summary never holds NaN.
    """
    from .metrics import (
        bearing_names_of,
        life_names_of,
        mesh_names_of,
        n_bearings_of,
        summary_names,
    )

    rows = list(rows)
    names = summary_names(max(n_bearings_of(rows[0]) if rows else 4, 1),
                          mesh_names=mesh_names_of(rows[0]) if rows else (),
                          bearing_names=bearing_names_of(rows[0]) if rows else ())
    names += life_names_of(rows[0]) if rows else ()
    header = ("overload_g", *names)
    for i, r in enumerate(rows):
        keys = set(r)
        if keys != set(header):
            raise ValueError(f"write_summary_csv: row {i} has missing columns "
                             f"{sorted(set(header) - keys)} and unknown columns "
                             f"{sorted(keys - set(header))}")
        bad = [h for h in header if not math.isfinite(float(r[h]))]
        if bad:
            raise ValueError(f"write_summary_csv: row {i} (overload {float(r['overload_g']):g} "
                             f"g) has non-finite values in {bad[:5]}"
                             f"{' ...' if len(bad) > 5 else ''}")
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerow(["g", *(summary_units(n) for n in names)])
        for r in rows:
            w.writerow([repr(float(r[h])) for h in header])


def read_summary_csv(path: str | os.PathLike) -> list[dict[str, float]]:
    """Read a `summary.csv` back as rows of floats (the units row is checked and skipped)."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        units = next(reader, None)
        if units is None or units[:1] != ["g"]:
            raise ValueError(f"read_summary_csv: {path}: the second row must be the units row "
                             "(starting with 'g')")
        return [{k: float(v) for k, v in zip(header, r)} for r in reader]


def summary_csv_units(path: str | os.PathLike) -> dict[str, str]:
    """The units row of a `summary.csv`: column name -> unit."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        return dict(zip(next(reader), next(reader)))


#: the hidden file in an output folder that lists what jaxgear wrote there
MANIFEST = ".jaxgear-outputs"


def write_results(
    directory: str | os.PathLike,
    *,
    rows: Sequence[Mapping[str, float]],
    dataset=None,
    figures: Mapping[str, Any] | None = None,
) -> list[pathlib.Path]:
    """Write `summary.csv`, `results.nc` and PNG figures into `directory`, all or nothing.

    Everything is first written into a temporary folder beside `directory` and moved into
    place only when all files are written; on any error the temporary folder is removed and
    `directory` is left as it was. What an earlier call wrote into `directory` (listed in its
    hidden `.jaxgear-outputs` file, and the files of the same names) is removed, so no stale
    figure sits next to new results; files jaxgear did not write are kept.

    **Arguments:**

    - `directory`: the output folder (created if needed).
    - `rows`: summary rows (see :func:`summary_rows`).
    - `dataset`: an `xarray.Dataset` written as `results.nc` (engine h5netcdf).
    - `figures`: name -> matplotlib `Figure`, written as `name.png`.

    **Returns:** the paths written.
    """
    out = pathlib.Path(directory)
    if out.exists() and not out.is_dir():
        raise ValueError(f"write_results: output path {str(out)!r} exists and is not a folder")
    parent = out.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; the result folder should not be
        write_summary_csv(tmp / SUMMARY_CSV, rows)
        if dataset is not None:
            dataset.to_netcdf(tmp / RESULTS_NC, engine="h5netcdf")
        for name, fig in (figures or {}).items():
            fig.savefig(tmp / f"{name}.png", dpi=110)
        names = sorted(p.name for p in tmp.iterdir())
        (tmp / MANIFEST).write_text("".join(n + "\n" for n in names), encoding="utf-8")
        if not out.exists():
            os.replace(tmp, out)
        else:
            for n in _owned(out):
                if n not in names and (out / n).is_file():
                    (out / n).unlink()
            for n in (*names, MANIFEST):
                os.replace(tmp / n, out / n)
            tmp.rmdir()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return [out / n for n in names]


def _owned(out: pathlib.Path) -> list[str]:
    """The files an earlier `write_results` put into `out` (plain names only)."""
    m = out / MANIFEST
    if not m.is_file():
        return []
    names = [ln.strip() for ln in m.read_text(encoding="utf-8").splitlines()]
    return [n for n in names if n and "/" not in n and "\\" not in n and not n.startswith(".")]


def default_compilation_cache_dir() -> pathlib.Path:
    """`$JAXGEAR_CACHE/jax-compilation` if `JAXGEAR_CACHE` is set, else
    `~/.cache/jaxgear/jax-compilation`."""
    env = os.environ.get("JAXGEAR_CACHE")
    base = pathlib.Path(env) if env else pathlib.Path.home() / ".cache" / "jaxgear"
    return base / "jax-compilation"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> pathlib.Path:
    """Switch on JAX's persistent compilation cache, so that a second run does not recompile.

    Changes JAX's global configuration, so the library never calls it by itself: the `jaxgear`
    command calls it at its entry point; scripts and experiments may call it at their start.

    **Arguments:**

    - `path`: the cache folder (default :func:`default_compilation_cache_dir`).

    **Returns:** the cache folder.
    """
    import jax

    d = pathlib.Path(path) if path is not None else default_compilation_cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(d))
    # cache every compiled program: the many small build-time ones add up too
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return d
