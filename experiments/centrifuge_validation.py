"""Reference study, part 2: the centrifuge test rig at 0, 10, 20 and 30 g (docs/reference-cases.md).

The rig gearbox sits on a 7.8 m centrifuge arm turning at 0, 33.8, 47.9 and 58.6 r/min
(`jaxgear.RotatingBase`; Ω²R ≈ 0, 10, 20, 30 g along body +x, plus Coriolis, centripetal
gradient and gyroscopic terms, docs/maneuvers.md). All four cases run in one vmapped
`jaxgear.sweep`.
The output is what the rig's accelerometer measures: the x acceleration of the casing
measurement node (input-end bearing housing), sampled at 10 240 Hz. Written to
`experiments/out/centrifuge_validation/`:

- `summary.csv`, `results.nc` — the summary metrics (docs/outputs.md) and the full sweep Dataset
  (its `overload_g` coordinate is the centrifugal acceleration Ω²R in g);
- `lines.csv` — amplitudes of the leading spectral lines (mesh harmonics k·f_m and the largest
  labelled peaks) at each g;
- figures `acceleration_time` (time histories over the window, whole shaft revolutions),
  `acceleration_spectra` (amplitude spectra to 5 kHz, peaks labelled with f_s, f_m and their
  harmonics/sidebands, `jaxgear.metrics.spectral_peaks`) and `lines_vs_g`.

Run from the repository root:

    python experiments/centrifuge_validation.py    # case defaults: 0.08 s window, 0.04 s transient

No model parameter is adjusted to any measured spectrum.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import jaxgear as jg
from jaxgear import io as jio
from jaxgear.metrics import amplitude_spectrum, spectral_peaks

OUT = pathlib.Path(__file__).resolve().parent / "out" / "centrifuge_validation"
ARM_RADIUS = 7.8  # m (docs/maneuvers.md, docs/reference-cases.md)
SPEEDS_RPM = (0.0, 33.8, 47.9, 58.6)  # 0, ≈10, ≈20, ≈30 g
F_MAX = 5000.0  # Hz, upper end of the spectra (Nyquist of 10 240 Hz is 5 120 Hz)


def _peaks(f, a, sample_rate, model, n=6):
    """The `n` largest lines of one spectrum below F_MAX, labelled by the package's peak
    picker (`jaxgear.metrics.spectral_peaks`: unresolved sidebands unlabelled, alias images
    marked); an unlabelled line is shown by its frequency."""
    peaks = spectral_peaks(f, a, sample_rate=sample_rate, f_mesh=model.f_mesh,
                           f_shaft1=model.f_shaft1, f_shaft2=model.f_shaft2, n_peaks=n,
                           f_max=F_MAX, max_harmonic=int(F_MAX // model.f_mesh) + 1)
    return [(p.index, p.label or f"{p.frequency:.0f} Hz") for p in peaks]


def _lines(acc, f, a, model, sample_rate):
    """The leading spectral lines: mesh harmonics below F_MAX and the largest labelled peaks."""
    bins = {}
    for k in range(1, int(F_MAX // model.f_mesh) + 1):
        j = int(np.argmin(np.abs(f - k * model.f_mesh)))
        bins[j] = f"{k if k > 1 else ''}fm"
    for i in range(a.shape[0]):
        for j, lab in _peaks(f, a[i], sample_rate, model):
            bins.setdefault(int(j), lab)
    order = sorted(bins)
    return [(bins[j], float(f[j]), a[:, j]) for j in order]


def shaft_first_moments(case, a_w: float) -> tuple[float, float]:
    """Total mass of the two gear shafts (kg) and its first moment Σ m x about the body y-z
    plane (kg·m), from the case data: the driven shaft's axis lies at x = a_w cos γ."""
    m_tot, s_x = 0.0, 0.0
    for s, x in ((case.driving_shaft, 0.0),
                 (case.driven_shaft, a_w * math.cos(case.gear_pair.position_angle))):
        rho = s.material.rho
        m = sum(rho * math.pi / 4 * (g.d_outer**2 - g.d_inner**2) * g.length for g in s.segments)
        m += sum(d.mass for d in s.disks)
        m_tot, s_x = m_tot + m, s_x + m * x
    return m_tot, s_x


def _figures(sw, model, lines):
    R = jax.tree_util.tree_map(np.asarray, sw.responses)
    g = np.asarray(sw.overload_g)
    ts = R.ts[0]
    fs = 1.0 / (ts[1] - ts[0])
    acc = R.accel_measurement[:, :, 0]
    f, a = amplitude_spectrum(acc, fs)
    df = f[1] - f[0]
    n = len(g)
    figs = {}
    rev = 1e3 / model.f_shaft1
    fig, ax = plt.subplots(n, 1, figsize=(11, 2.2 * n), sharex=True, sharey=True,
                           constrained_layout=True)
    for i in range(n):
        t_ms = (ts - ts[0]) * 1e3
        ax[i].plot(t_ms, acc[i], lw=0.6)
        for k in range(1, int(t_ms[-1] // rev) + 1):
            ax[i].axvline(k * rev, color="0.6", lw=0.6, ls=":")
        rpm = _arm_rpm(sw)[i]
        ax[i].set(ylabel="a_x (m/s²)", title=f"{g[i]:.1f} g (arm {rpm:.1f} r/min)")
    ax[-1].set_xlabel(f"time in window (ms); dotted: driving-shaft revolutions ({rev:.0f} ms)")
    figs["acceleration_time"] = fig

    fig, ax = plt.subplots(n, 1, figsize=(11, 2.4 * n), sharex=True, constrained_layout=True)
    for i in range(n):
        sel = f <= F_MAX
        ax[i].semilogy(f[sel], a[i, sel], lw=0.7)
        for j, lab in _peaks(f, a[i], fs, model):
            ax[i].annotate(lab, (f[j], a[i, j]), textcoords="offset points", xytext=(2, 3),
                           fontsize=7)
        ax[i].set(ylabel="amplitude (m/s²)", title=f"{g[i]:.1f} g", ylim=(a[i, sel].max() * 1e-4,
                                                                         a[i, sel].max() * 3))
    ax[-1].set_xlabel(f"frequency (Hz); f_m = {model.f_mesh:.0f} Hz, f_s1 = {model.f_shaft1:.1f} "
                      f"Hz, f_s2 = {model.f_shaft2:.2f} Hz; bin {df:.2f} Hz")
    figs["acceleration_spectra"] = fig

    fig, ax = plt.subplots(1, 1, figsize=(8, 5), constrained_layout=True)
    top = sorted(lines, key=lambda L: -L[2].max())[:8]
    for lab, fl, amp in top:
        ax.plot(g, amp, "o-", ms=4, label=f"{lab} ({fl:.0f} Hz)")
    ax.set(xlabel="centrifugal acceleration Ω²R (g)", ylabel="line amplitude (m/s²)",
           title="leading lines of the casing x acceleration vs g", yscale="log")
    ax.legend(fontsize=7)
    figs["lines_vs_g"] = fig
    return figs


def _arm_rpm(sw) -> np.ndarray:
    """Arm speeds (r/min) of a rig sweep, from its centrifugal acceleration (g)."""
    g = np.asarray(sw.overload_g)
    return np.sqrt(np.maximum(g, 0.0) * jg.G0 / ARM_RADIUS) * 60.0 / (2.0 * math.pi)


def main(
    duration: float | None = None,
    transient: float | None = None,
    out: str | pathlib.Path | None = None,
    *,
    speeds_rpm=SPEEDS_RPM,
    casing_mesh_size: float | None = None,
    figures: bool = True,
    verbose: bool = True,
) -> dict:
    """Run the centrifuge study and write its outputs (see the module docstring).

    **Arguments:**

    - `duration`, `transient`: kept window and discarded transient, s (default: the case's,
      0.08 s = two driving-shaft revolutions, and 0.04 s).
    - `out`: output folder (default `experiments/out/centrifuge_validation`).
    - `speeds_rpm`: arm speeds, r/min (default 0, 33.8, 47.9, 58.6).
    - `casing_mesh_size`: casing solid-mesh size, m (default: the case's, 15 mm).
    - `figures`: write the PNG figures.

    **Returns:** dict with `case`, `model`, `sweep`, `lines` (label, f Hz, amplitudes per case),
    `spectrum` (f, amplitudes), `balance` (bearing x force sums vs the centrifugal load),
    `table` (Markdown), `timings` (s), `paths`.
    """
    log = print if verbose else (lambda *a, **k: None)
    out = OUT if out is None else pathlib.Path(out)
    case = jg.cases.centrifuge_rig_linear()
    if casing_mesh_size is not None:
        case = dataclasses.replace(case, casing=dataclasses.replace(case.casing,
                                                                    mesh_size=casing_mesh_size))
    timings = {}
    t0 = time.perf_counter()
    model = jg.build(case)
    timings["build"] = time.perf_counter() - t0
    log(f"built {case.name}: {model.n_dof} DOF, {model.n_modes} Ritz modes, f_m = "
        f"{model.f_mesh:.1f} Hz, f_s = {model.f_shaft1:.1f} / {model.f_shaft2:.2f} Hz "
        f"({timings['build']:.1f} s)")

    speeds = jnp.asarray(speeds_rpm, dtype=float)
    maneuvers = eqx.filter_vmap(lambda s: jg.RotatingBase(ARM_RADIUS, speed_rpm=s))(speeds)
    settings = {k: v for k, v in (("duration", duration), ("transient", transient))
                if v is not None}
    t0 = time.perf_counter()
    sw = jg.sweep(model, maneuvers=maneuvers, **settings)
    jax.block_until_ready(sw.summary)
    timings["sweep"] = time.perf_counter() - t0
    log(f"sweep of {speeds.shape[0]} arm speeds: {timings['sweep']:.1f} s, "
        f"{int(np.asarray(sw.responses.num_steps).max())} solver steps per case")

    t0 = time.perf_counter()
    R = jax.tree_util.tree_map(np.asarray, sw.responses)
    g = np.asarray(sw.overload_g)
    ts = R.ts[0]
    fs = 1.0 / (ts[1] - ts[0])
    acc = R.accel_measurement[:, :, 0]
    f, a = amplitude_spectrum(acc, fs)
    lines = _lines(acc, f, a, model, fs)

    # bearing force balance along x: Σ F_b,x = Ω² (m R + Σ m x) (centrifugal d'Alembert load)
    m_tot, s_x = shaft_first_moments(case, float(model.mesh.mesh.geometry.a_w))
    omega = np.asarray(speeds) * 2 * math.pi / 60
    balance = {"sum_x": R.bearing_loads[..., 0].sum(-1).mean(-1),
                   "centrifugal_x": omega**2 * (m_tot * ARM_RADIUS + s_x), "mass": m_tot}

    rows = jio.summary_rows(sw.summary, sw.overload_g)
    ds = jio.sweep_to_xarray(sw, case=case)
    ds["overload_g"].attrs.update(long_name="centrifugal acceleration Ω²R along body +x at the "
                                  "body origin, in g (G0 = 9.80665 m/s^2)")
    ds = ds.assign_coords(arm_speed_rpm=("overload_g", np.asarray(speeds),
                                         {"units": "rpm", "long_name": "centrifuge arm speed"}))
    figs = _figures(sw, model, lines) if figures else {}
    paths = jio.write_results(out, rows=rows, dataset=ds, figures=figs)
    for fig in figs.values():
        plt.close(fig)
    with open(out / "lines.csv", "w", encoding="utf-8") as fh:
        fh.write("label,frequency_Hz," + ",".join(f"amp_{x:.1f}g_m_per_s2" for x in g) + "\n")
        fh.writelines(f"{lab},{fl!r}," + ",".join(repr(float(v)) for v in amp) + "\n" for lab, fl, amp in lines)
    paths.append(out / "lines.csv")

    top = sorted(lines, key=lambda L: -L[2].max())[:10]
    hdr = "| line | f (Hz) | " + " | ".join(f"{x:.1f} g" for x in g) + " |"
    table = [hdr, "|" + "---|" * (2 + len(g))]
    for lab, fl, amp in sorted(top, key=lambda L: L[1]):
        table.append(f"| {lab} | {fl:.1f} | " + " | ".join(f"{v:.4g}" for v in amp) + " |")
    S = {k: np.asarray(v) for k, v in sw.summary.items()}
    table.append("| RMS a_x (m/s²) | | " + " | ".join(f"{v:.4g}" for v in S["casing_accel_x_std"])
                 + " |")
    table = "\n".join(table)
    (out / "table.md").write_text(table + "\n", encoding="utf-8")
    paths.append(out / "table.md")
    timings["outputs"] = time.perf_counter() - t0
    log(table)
    log("bearing x force balance: Σ F_b,x = " + ", ".join(f"{v:.2f}" for v in balance["sum_x"])
        + " N; Ω²(mR + Σmx) = " + ", ".join(f"{v:.2f}" for v in balance["centrifugal_x"]) + " N")
    log(f"wrote {len(paths)} files to {out} (outputs {timings['outputs']:.1f} s)")
    return {"case": case, "model": model, "sweep": sw, "lines": lines, "spectrum": (f, a), "balance": balance,
                "table": table, "timings": timings, "paths": paths}


def _cli(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=None, help="kept window, s")
    p.add_argument("--transient", type=float, default=None, help="discarded transient, s")
    p.add_argument("--out", default=None, help="output folder")
    p.add_argument("--casing-mesh-size", type=float, default=None, help="casing mesh size, m")
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    r = main(a.duration, a.transient, a.out, casing_mesh_size=a.casing_mesh_size)
    print(f"total wall time {time.perf_counter() - t0:.1f} s; timings {r['timings']}")


if __name__ == "__main__":
    # JAX's persistent compilation cache: a second run of the study does not recompile
    jg.io.enable_compilation_cache()  # the same cache as the jaxgear command
    sys.exit(_cli())
