"""Matplotlib figures of the MODEL.md §7 outputs (an edge module: SI in, display units out).

Every function takes `ax=None` (a new figure is made when None) and returns the axes, in the
manner of ROSS's `plot_*` (STYLE.md 15). Units are chosen here, at plot time: displacements,
transmission error, backlash and centre-distance offset in µm, mesh stiffness in N/µm, forces
in N or kN (kN once the largest value reaches 1 kN), contact stress in MPa, accelerations in g.
Nothing here sets a backend or rcParams; the CLI selects Agg itself.

Quantity names (for :func:`plot_time_history` and :func:`plot_spectrum`): the keys of
`Response.mesh` (`stiffness`, `dte`, `ste`, `backlash`, `deflection`, `force_normal`,
`force_tangential`, `force_radial`, `force_axial`, `center_distance_offset`,
`contact_stress`, `contact_length`), `input_disp_{x,y,z}`, `output_disp_{x,y,z}`,
`casing_accel_{x,y,z}` and `bearing{1..4}_{x,y,z,radial}` (see :data:`QUANTITIES`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .metrics import (
    LABELLED_HARMONICS,
    amplitude_spectrum,
    check_sample_rate,
    sample_rate_of,
    spectral_peaks,
)
from .units import G0

__all__ = [
    "QUANTITIES",
    "plot_time_history",
    "plot_spectrum",
    "plot_bearing_loads",
    "plot_sweep",
    "run_figures",
    "sweep_figures",
]

_AXES = {"x": 0, "y": 1, "z": 2}

# kind -> (display unit, factor SI -> display)   (force is chosen by magnitude)
_DISPLAY = {
    "length": ("µm", 1e6),
    "stiffness": ("N/µm", 1e-6),
    "stress": ("MPa", 1e-6),
    "accel": ("g", 1.0 / G0),
    "angle": ("deg", 1.0),
    "force": ("N", 1.0),
}

_MESH_KINDS = {
    "stiffness": ("stiffness", "mesh stiffness k_m"),
    "dte": ("length", "dynamic transmission error δ"),
    "ste": ("length", "static transmission error e"),
    "backlash": ("length", "backlash half gap b"),
    "deflection": ("length", "mesh deflection Δ_m"),
    "force_normal": ("force", "normal mesh force F_n"),
    "force_tangential": ("force", "tangential mesh force F_T"),
    "force_radial": ("force", "radial mesh force F_r"),
    "force_axial": ("force", "axial mesh force F_a"),
    "center_distance_offset": ("length", "centre-distance offset Δa"),
    "contact_stress": ("stress", "Hertzian contact stress σ_H"),
    "contact_length": ("length", "contact line length"),
}


def _quantities() -> dict[str, tuple[str, str]]:
    q = dict(_MESH_KINDS)
    for ax in _AXES:
        q[f"input_disp_{ax}"] = ("length", f"input node displacement {ax}")
        q[f"output_disp_{ax}"] = ("length", f"output node displacement {ax}")
        q[f"casing_accel_{ax}"] = ("accel", f"casing acceleration {ax}")
    for i in range(1, 5):
        for c in ("x", "y", "z", "radial"):
            q[f"bearing{i}_{c}"] = ("force", f"bearing {i} load {c}")
    return q


#: quantity name -> (kind, label)
QUANTITIES: dict[str, tuple[str, str]] = _quantities()


def _signal(res, quantity: str, case_index: int | None) -> np.ndarray:
    """The SI time history of `quantity`, shape (T,)."""
    if quantity not in QUANTITIES:
        raise ValueError(f"unknown quantity {quantity!r}; known quantities are {sorted(QUANTITIES)}")
    if quantity in _MESH_KINDS:
        x = np.asarray(res.mesh[quantity])
    elif quantity.startswith(("input_disp_", "output_disp_", "casing_accel_")):
        src = {"input_disp": res.input_disp, "output_disp": res.output_disp,
               "casing_accel": res.accel_measurement}[quantity.rsplit("_", 1)[0]]
        x = np.asarray(src)[..., _AXES[quantity[-1]]]
    else:
        from .bearing import bearing_load_components

        i, c = int(quantity[7]), quantity.split("_", 1)[1]
        x = np.asarray(bearing_load_components(res.bearing_loads[..., i - 1, :])[c])
    return _pick(x, case_index, "time history")


def _pick(x: np.ndarray, case_index: int | None, what: str) -> np.ndarray:
    if x.ndim == 2:
        if case_index is None:
            raise ValueError(f"this {what} is batched ({x.shape[0]} cases): give case_index")
        return x[case_index]
    return x


def _display(kind: str, values: np.ndarray) -> tuple[str, float]:
    if kind == "force":
        big = np.nanmax(np.abs(values)) if values.size else 0.0
        return ("kN", 1e-3) if big >= 1e3 else ("N", 1.0)
    return _DISPLAY[kind]


def _new_ax(ax):
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    return Figure(figsize=(6.4, 4.0), layout="constrained").subplots()


def plot_time_history(res, quantity: str, ax=None, *, case_index: int | None = None):
    """Time history of `quantity` over the kept window (time in ms, value in display units).

    **Arguments:**

    - `res`: a :class:`jaxgear.Response` (batched ones need `case_index`).
    - `quantity`: a name of :data:`QUANTITIES`.
    - `ax`: matplotlib axes to draw on (default: a new figure).

    **Returns:** the axes.
    """
    x = _signal(res, quantity, case_index)
    ts = _pick(np.asarray(res.ts), case_index, "time axis")
    kind, label = QUANTITIES[quantity]
    unit, fac = _display(kind, x)
    ax = _new_ax(ax)
    ax.plot(ts * 1e3, x * fac, lw=0.9)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel(f"{label} [{unit}]")
    ax.grid(True, alpha=0.3)
    return ax


def plot_spectrum(res, quantity: str, ax=None, *, n_peaks: int = 4, case_index: int | None = None,
                  f_max: float | None = None):
    """One-sided amplitude spectrum of `quantity` with its largest lines labelled.

    The spectrum is :func:`jaxgear.metrics.amplitude_spectrum` and the lines are picked and
    labelled by :func:`jaxgear.metrics.spectral_peaks`: combinations of the mesh frequency f_m
    and the shaft frequencies f_s1, f_s2 (docs/outputs.md), sidebands only where the window
    resolves them, alias images of mesh harmonics above Nyquist marked "alias of k fm" (grey),
    other lines by their frequency.

    **Arguments:**

    - `res`: a :class:`jaxgear.Response` (batched ones need `case_index`).
    - `quantity`: a name of :data:`QUANTITIES`.
    - `ax`: matplotlib axes to draw on (default: a new figure).
    - `n_peaks`: how many lines to label.
    - `f_max`: upper end of the frequency axis, Hz (default: (3 + 1/2) f_m, at most Nyquist).

    **Returns:** the axes.
    """
    x = np.asarray(_signal(res, quantity, case_index), dtype=float)
    ts = _pick(np.asarray(res.ts), case_index, "time axis")
    rate = sample_rate_of(ts)
    f, amp = amplitude_spectrum(x, rate)
    f_m = float(res.f_mesh)
    top = min((LABELLED_HARMONICS + 0.5) * f_m if f_max is None else f_max, 0.5 * rate)
    band = (f > 0.0) & (f <= top + 1e-9)
    kind, label = QUANTITIES[quantity]
    unit, fac = _display(kind, amp[band])
    ax = _new_ax(ax)
    ax.vlines(f[band], 0.0, amp[band] * fac, lw=1.2)
    ax.set_xlim(0.0, top)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"{label} [{unit}]")
    ax.grid(True, alpha=0.3)
    for p in spectral_peaks(f, amp, sample_rate=rate, f_mesh=f_m, f_shaft1=float(res.f_shaft1),
                            f_shaft2=float(res.f_shaft2), n_peaks=n_peaks, f_max=top):
        ax.annotate(p.label or f"{p.frequency:.0f} Hz", (p.frequency, p.amplitude * fac),
                    textcoords="offset points", xytext=(0, 3), ha="center", fontsize=8,
                    color="0.5" if p.aliased else "k", style="italic" if p.aliased else "normal")
    peak = float(np.max(amp[band]) * fac) if band.any() else 0.0
    ax.set_ylim(0.0, max(peak * 1.15, 1e-30))
    return ax


def plot_bearing_loads(obj, ax=None, *, case_index: int | None = None):
    """Radial loads of bearings 1–4: against overload for a :class:`jaxgear.Sweep`
    (the window means), or against time for a :class:`jaxgear.Response`.

    **Returns:** the axes.
    """
    ax = _new_ax(ax)
    if hasattr(obj, "summary"):
        og = np.asarray(obj.overload_g)
        ys = [np.asarray(obj.summary[f"bearing{i}_radial_mean"]) for i in range(1, 5)]
        unit, fac = _display("force", np.concatenate(ys))
        for i, y in enumerate(ys, 1):
            ax.plot(og, y * fac, "o-", label=f"bearing {i}")
        ax.set_xlabel("overload along x [g]")
        ax.set_ylabel(f"mean radial bearing load [{unit}]")
    else:
        ts = _pick(np.asarray(obj.ts), case_index, "time axis")
        ys = [_signal(obj, f"bearing{i}_radial", case_index) for i in range(1, 5)]
        unit, fac = _display("force", np.concatenate(ys))
        for i, y in enumerate(ys, 1):
            ax.plot(ts * 1e3, y * fac, lw=0.9, label=f"bearing {i}")
        ax.set_xlabel("time [ms]")
        ax.set_ylabel(f"radial bearing load [{unit}]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return ax


def _summary_kind(name: str) -> str:
    from .io import summary_units

    return {"m": "length", "N": "force", "N/m": "stiffness", "Pa": "stress", "m/s^2": "accel",
            "deg": "angle"}[summary_units(name)]


def plot_sweep(sweep, names: str | Sequence[str], ax=None):
    """Summary metrics `names` (of `jaxgear.SUMMARY_NAMES`, all of one unit) against overload.

    **Returns:** the axes.
    """
    names = [names] if isinstance(names, str) else list(names)
    if not names:
        raise ValueError("plot_sweep: names is empty")
    unknown = [n for n in names if n not in sweep.summary]
    if unknown:
        raise ValueError(f"plot_sweep: unknown summary metric(s) {unknown}")
    kinds = {n: _summary_kind(n) for n in names}
    if len(set(kinds.values())) != 1:
        raise ValueError(f"plot_sweep: metrics of different units on one axes: {kinds}")
    kind = kinds[names[0]]
    og = np.asarray(sweep.overload_g)
    ys = [np.asarray(sweep.summary[n]) for n in names]
    unit, fac = _display(kind, np.concatenate([np.atleast_1d(y) for y in ys]))
    ax = _new_ax(ax)
    for n, y in zip(names, ys):
        ax.plot(og, y * fac, "o-", label=n)
    ax.set_xlabel("overload along x [g]")
    ax.set_ylabel(f"[{unit}]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return ax


def _grid(nrows: int, ncols: int, title: str):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0 * ncols, 2.8 * nrows), layout="constrained")
    fig.suptitle(title)
    return fig, np.atleast_1d(fig.subplots(nrows, ncols)).reshape(-1)


_RUN_HISTORIES = ("dte", "stiffness", "center_distance_offset", "backlash", "force_normal",
                  "contact_stress", "input_disp_x", "output_disp_x")
_RUN_SPECTRA = ("dte", "casing_accel_x", "input_disp_x", "stiffness")


def run_figures(res, *, title: str = "") -> dict:
    """The CLI's figures of one simulation: name -> matplotlib Figure.

    `time_histories` (mesh and node quantities of MODEL.md §7), `spectra` (DTE, casing
    acceleration, input displacement, mesh stiffness) and `bearing_loads`.
    """
    check_sample_rate(sample_rate_of(np.asarray(res.ts)), float(res.f_mesh))
    figs = {}
    fig, axes = _grid(4, 2, f"{title} time histories".strip())
    for q, ax in zip(_RUN_HISTORIES, axes):
        plot_time_history(res, q, ax)
    figs["time_histories"] = fig
    fig, axes = _grid(2, 2, f"{title} amplitude spectra".strip())
    for q, ax in zip(_RUN_SPECTRA, axes):
        plot_spectrum(res, q, ax)
    figs["spectra"] = fig
    fig, axes = _grid(1, 1, f"{title} bearing loads".strip())
    plot_bearing_loads(res, axes[0])
    figs["bearing_loads"] = fig
    return figs


def sweep_figures(sweep, *, title: str = "") -> dict:
    """The CLI's figures of a sweep: name -> matplotlib Figure.

    `sweep_bearing_loads` (mean radial loads against overload) and `sweep_mesh` (centre-distance
    offset, mesh stiffness, DTE, backlash, mesh forces, contact stress, node displacements).
    """
    figs = {}
    fig, axes = _grid(1, 1, f"{title} bearing loads".strip())
    plot_bearing_loads(sweep, axes[0])
    figs["sweep_bearing_loads"] = fig
    fig, axes = _grid(3, 2, f"{title} mesh and displacements against overload".strip())
    panels = (
        ("center_distance_offset_mean", "backlash_mean"),
        ("mesh_stiffness_mean", "mesh_stiffness_fm_amp"),
        ("dte_mean", "dte_rms", "dte_fm_amp"),
        ("mesh_force_radial_rms", "mesh_force_axial_rms", "mesh_force_tangential_rms"),
        ("contact_stress_mean", "contact_stress_fm_amp"),
        ("input_disp_x_mean", "output_disp_x_mean"),
    )
    for names, ax in zip(panels, axes):
        plot_sweep(sweep, names, ax)
    figs["sweep_mesh"] = fig
    return figs
