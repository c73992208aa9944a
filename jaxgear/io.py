"""Results to files: responses and sweeps as labelled xarray Datasets (netCDF), summaries as CSV.

This is an edge module (DESIGN.md): it turns JAX arrays into NumPy, SI values stay SI, and
every variable carries its `units` attribute. The Dataset layout (MODEL.md §7 quantities):

- dimensions `overload_g` (cases; present for sweeps, and for single runs given an overload),
  `time` (s), `frequency` (Hz, one-sided amplitude spectra over the whole-period window),
  `bearing` (1..4, DESIGN.md numbering), `component` (`x`, `y`, `z`, `radial` of a bearing
  force) and `axis` (`x`, `y`, `z` of a node displacement, rotation or acceleration);
- time histories: `input_displacement`, `input_rotation`, `output_displacement`,
  `output_rotation` (power input / output nodes), `casing_acceleration` (measurement node,
  relative to the body frame), `bearing_load` (force of bearing i), `bearing_load_angle`
  (atan2(F_y, F_x), deg), `bearing_moment`, and `mesh_<name>` for every mesh output of
  :class:`jaxgear.Response` (`mesh_stiffness`, `mesh_dte`, `mesh_backlash`, ...);
- spectra: `<name>_spectrum` (dimension `frequency` instead of `time`) for every time history
  except the bearing load angle;
- the summary metrics (`jaxgear.SUMMARY_NAMES`), one value per case, and `solver_result`
  (0 = success, else the diffrax result code, message in its attributes);
- attributes: `jaxgear_version`, `case_name`, `case_toml` (the full case file text, for
  provenance, when the case is given), `f_mesh`, `f_shaft1`, `f_shaft2` (Hz), `created`.
"""

from __future__ import annotations

import csv
import datetime
import os
import pathlib
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "MESH_UNITS",
    "summary_units",
    "response_to_xarray",
    "sweep_to_xarray",
    "summary_rows",
    "write_summary_csv",
    "read_summary_csv",
    "write_results",
    "SUMMARY_CSV",
    "RESULTS_NC",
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
    "input_displacement": "displacement of the power input node (driving shaft)",
    "input_rotation": "rotation of the power input node (driving shaft)",
    "output_displacement": "displacement of the power output node (driven shaft)",
    "output_rotation": "rotation of the power output node (driven shaft)",
    "casing_acceleration": "acceleration of the casing measurement node relative to the body frame",
    "bearing_load": "force transmitted by each bearing (shaft on casing), body frame",
    "bearing_load_angle": "angle atan2(F_y, F_x) of the bearing radial force",
    "bearing_moment": "moment transmitted by each bearing, body frame",
    "mesh_stiffness": "time-varying mesh stiffness k_m",
    "mesh_dte": "dynamic (loaded) transmission error: relative displacement along the LoA",
    "mesh_ste": "static (unloaded) transmission error e(t)",
    "mesh_backlash": "backlash half gap b(t)",
    "mesh_deflection": "mesh deflection (dead zone of dte - ste)",
    "mesh_force_normal": "normal mesh force F_n",
    "mesh_force_tangential": "tangential mesh force F_T",
    "mesh_force_radial": "radial mesh force F_r",
    "mesh_force_axial": "axial mesh force F_a",
    "mesh_center_distance_offset": "operating centre-distance offset Δa(t)",
    "mesh_contact_stress": "Hertzian contact stress",
    "mesh_contact_length": "total length of the contact lines",
}


def summary_units(name: str) -> str:
    """The SI unit of the summary metric `name` (one of `jaxgear.SUMMARY_NAMES`)."""
    if name.endswith("_angle_deg"):
        return "deg"
    if name.startswith("bearing") or name.startswith("mesh_force"):
        return "N"
    if name.startswith("mesh_stiffness"):
        return "N/m"
    if name.startswith("contact_stress"):
        return "Pa"
    if name.startswith("casing_accel"):
        return "m/s^2"
    if name.startswith(("center_distance", "dte", "backlash", "input_disp", "output_disp")):
        return "m"
    raise ValueError(f"summary_units: unknown summary metric name {name!r}")


def _np(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _var(dims, data, units: str, name: str):
    attrs = {"units": units}
    if name in _LONG_NAMES:
        attrs["long_name"] = _LONG_NAMES[name]
    return (dims, data, attrs)


def _result_codes(result) -> np.ndarray:
    return np.asarray(getattr(result, "_value", result)).astype(np.int64)


def _result_message(code: int) -> str:
    import diffrax as dfx

    msgs = dfx.RESULTS._index_to_message
    return msgs[code] if 0 <= code < len(msgs) else f"unknown result code {code}"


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
    for k in sorted(res.mesh):
        out[f"mesh_{k}"] = (lead + ("time",), _np(res.mesh[k]), MESH_UNITS.get(k, ""))
    return out


def _spectrum(data: np.ndarray, time_axis: int, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum along `time_axis` (same convention as metrics.amplitude_spectrum)."""
    x = np.moveaxis(data, time_axis, -1)
    n = x.shape[-1]
    X = np.fft.rfft(x - x.mean(axis=-1, keepdims=True), axis=-1)
    amp = np.abs(X) * 2.0 / n
    amp[..., 0] = np.abs(X[..., 0]) / n
    return np.fft.rfftfreq(n, 1.0 / sample_rate), np.moveaxis(amp, -1, time_axis)


def _case_attrs(case) -> dict[str, Any]:
    if case is None:
        return {}
    from .casefile import case_to_toml

    return {"case_name": case.name, "case_toml": case_to_toml(case)}


def _base_attrs(res, case, title: str) -> dict[str, Any]:
    from . import __version__

    attrs: dict[str, Any] = {
        "title": title,
        "jaxgear_version": __version__,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "conventions": "SI units; body frame x flight direction, y up, z along the shafts "
        "(MODEL.md §1); bearings 1..4 as in DESIGN.md",
    }
    if res is not None:
        attrs.update(f_mesh=float(res.f_mesh), f_shaft1=float(res.f_shaft1),
                     f_shaft2=float(res.f_shaft2))
    attrs.update(_case_attrs(case))
    if "case_name" not in attrs:
        attrs["case_name"] = ""
    return attrs


def _dataset(res, summary: Mapping | None, overload_g, batched: bool, case, title: str):
    import xarray as xr

    data_vars: dict[str, Any] = {}
    coords: dict[str, Any] = {}
    if res is not None:
        ts = _np(res.ts)
        ts1 = ts[0] if batched else ts
        hist = _histories(res, batched)
        # the rate from the whole sample span, rounded to µHz against sampling round-off
        n_t = ts1.shape[0]
        sample_rate = round((n_t - 1) / float(ts1[-1] - ts1[0]), 6) if n_t > 1 else 1.0
        freq = None
        for name, (dims, arr, units) in hist.items():
            data_vars[name] = _var(dims, arr, units, name)
            if name == "bearing_load_angle":
                continue
            t_ax = dims.index("time")
            freq, amp = _spectrum(arr, t_ax, sample_rate)
            sdims = tuple("frequency" if d == "time" else d for d in dims)
            data_vars[f"{name}_spectrum"] = (sdims, amp, {
                "units": units,
                "long_name": f"one-sided amplitude spectrum of {name} (whole-period window)"})
        coords["time"] = ("time", ts1, {"units": "s", "long_name": "time"})
        coords["frequency"] = ("frequency", freq, {"units": "Hz", "long_name": "frequency"})
        coords["bearing"] = ("bearing", np.arange(1, 5), {
            "units": "1", "long_name": "bearing number (1, 2: driving shaft input / non-input "
            "end; 3, 4: driven shaft non-output / output end)"})
        coords["component"] = ("component", np.array(["x", "y", "z", "radial"]),
                               {"long_name": "bearing force component"})
        coords["axis"] = ("axis", np.array(["x", "y", "z"]), {"long_name": "body-frame axis"})
        codes = _result_codes(res.result)
        data_vars["solver_result"] = (("overload_g",) if batched else (), codes, {
            "units": "1", "long_name": "diffrax result code (0 = successful)",
            "messages": "; ".join(f"{i}: {m}" for i, m in enumerate(
                __import__("diffrax").RESULTS._index_to_message))})
        data_vars["num_steps"] = (("overload_g",) if batched else (),
                                  np.asarray(res.num_steps).astype(np.int64),
                                  {"units": "1", "long_name": "solver steps"})
    if summary is not None:
        for name, v in summary.items():
            v = _np(v)
            data_vars[name] = (("overload_g",) if batched else (), v, {
                "units": summary_units(name), "long_name": f"summary metric {name} (DESIGN.md)"})
    if batched:
        coords["overload_g"] = ("overload_g", _np(overload_g), {
            "units": "g", "long_name": "level-flight overload along body x, in g (G0 = 9.80665 m/s^2)"})
    ds = xr.Dataset(data_vars=data_vars, coords=coords,
                    attrs=_base_attrs(res, case, title))
    return ds


def response_to_xarray(res, *, case=None, overload_g: float | None = None):
    """One simulation as an `xarray.Dataset` (layout in the module docstring).

    **Arguments:**

    - `res`: a :class:`jaxgear.Response` (not batched).
    - `case`: the :class:`jaxgear.Case` it came from (name and TOML text go in the attributes).
    - `overload_g`: if given, the level-flight overload of the run (g); the Dataset then has a
      length-1 `overload_g` dimension, the same layout as a sweep's.

    **Returns:** an `xarray.Dataset`, SI units in each variable's `units` attribute, with the
    summary metrics of :func:`jaxgear.summarize` included.
    """
    from .metrics import summarize

    if _np(res.ts).ndim != 1:
        raise ValueError(f"response_to_xarray: res.ts has shape {_np(res.ts).shape}; a batched "
                         "Response belongs to a Sweep (use sweep_to_xarray)")
    summary = {k: _np(v) for k, v in summarize(res).items()}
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
    """Rows for :func:`write_summary_csv` from a summary dict (scalars or `(n,)` arrays)."""
    from .metrics import SUMMARY_NAMES

    og = np.atleast_1d(_np(overload_g))
    missing = [n for n in SUMMARY_NAMES if n not in summary]
    if missing:
        raise ValueError(f"summary_rows: summary lacks the metrics {missing}")
    cols = {n: np.atleast_1d(_np(summary[n])) for n in SUMMARY_NAMES}
    for n, v in cols.items():
        if v.shape != og.shape:
            raise ValueError(f"summary_rows: metric {n!r} has shape {v.shape}, overload_g {og.shape}")
    return [{"overload_g": float(og[i]), **{n: float(cols[n][i]) for n in SUMMARY_NAMES}}
            for i in range(og.shape[0])]


def write_summary_csv(path: str | os.PathLike, rows: Iterable[Mapping[str, float]]) -> None:
    """Write `summary.csv`: an `overload_g` column, then exactly `jaxgear.SUMMARY_NAMES`.

    Values are SI (overload in g), written with full (round-trip) precision; one row per case.
    A row with a missing or an unknown column raises `ValueError`.
    """
    from .metrics import SUMMARY_NAMES

    header = ("overload_g", *SUMMARY_NAMES)
    rows = list(rows)
    for i, r in enumerate(rows):
        keys = set(r)
        if keys != set(header):
            raise ValueError(f"write_summary_csv: row {i} has missing columns "
                             f"{sorted(set(header) - keys)} and unknown columns "
                             f"{sorted(keys - set(header))}")
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([repr(float(r[h])) for h in header])


def read_summary_csv(path: str | os.PathLike) -> list[dict[str, float]]:
    """Read a `summary.csv` back as rows of floats."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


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
    `directory` is left as it was. Files of the same names already in `directory` are replaced,
    other files there are kept.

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
        if not out.exists():
            os.replace(tmp, out)
        else:
            for n in names:
                os.replace(tmp / n, out / n)
            tmp.rmdir()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return [out / n for n in names]
