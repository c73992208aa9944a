"""Reference study, part 1: the accessory-gearbox stage under overload level flight.

Sweeps the level-flight overload a_e = −50 g … +50 g along body x in 10 g steps (docs/maneuvers.md,
maneuver 1; §8A) with one vmapped, once-compiled `jaxgear.sweep`, and writes to
`experiments/out/overload_sweep/`:

- `summary.csv` — one row per overload, the summary metric names of docs/outputs.md (SI units);
- `results.nc` — the sweep as an xarray Dataset (time histories, spectra, summaries);
- `extras.csv` — docs/outputs.md quantities that are not summary metrics (bearing-load RMS,
  tangential mesh-force peak-to-peak, STE/backlash spectral lines) and the force-balance check;
- PNG figures of every quantity of docs/outputs.md (`displacement`, `center_distance`,
  `mesh_stiffness`, `transmission_error`, `backlash`, `bearing_loads`, `mesh_force`,
  `contact_stress`, `casing_acceleration`).

Run from the repository root:

    python experiments/overload_sweep.py    # case defaults: 0.05 s window, 0.02 s transient

`main(duration=..., transient=..., out=..., overloads_g=..., casing_mesh_size=...)` runs the
same code path with other settings (the tests call it with tiny ones).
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

import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import jaxgear as jg
from jaxgear import io as jio
from jaxgear.metrics import amplitude_spectrum, spectral_peaks

OUT = pathlib.Path(__file__).resolve().parent / "out" / "overload_sweep"
OVERLOADS_G = tuple(float(g) for g in range(-50, 51, 10))
UM, MM = 1e6, 1e3  # m -> µm, m -> mm (plot scaling only)


# ------------------------------------------------------------------------------ plotting glue


def _label(ax, f, a, sample_rate, model, scale, fmax):
    """Annotate the largest spectral lines with their f_m / f_s labels (the package's peak
    picker: unresolved sidebands get none, alias images are marked)."""
    for p in spectral_peaks(f, a, sample_rate=sample_rate, f_mesh=model.f_mesh,
                            f_shaft1=model.f_shaft1, f_shaft2=model.f_shaft2, n_peaks=4,
                            f_max=fmax):
        if p.frequency < 1.0:
            continue
        ax.annotate(p.label or f"{p.frequency:.0f} Hz", (p.frequency, p.amplitude * scale),
                    textcoords="offset points", xytext=(2, 4), fontsize=7)


def _pick(og: np.ndarray) -> list[int]:
    """Indices of the most negative, the (nearest to) zero and the most positive overloads."""
    idx = [int(np.argmin(og)), int(np.argmin(np.abs(og))), int(np.argmax(og))]
    return sorted(set(idx), key=idx.index)


def _figures(sw, model, extras) -> dict:
    R = jax.tree_util.tree_map(np.asarray, sw.responses)
    S = {k: np.asarray(v) for k, v in sw.summary.items()}
    og = np.asarray(sw.overload_g)
    ts = R.ts[0]
    t_ms = (ts - ts[0]) * 1e3
    fs = 1.0 / (ts[1] - ts[0])
    fmax = 4.5 * model.f_mesh
    sel = _pick(og)
    figs = {}

    def hist_spec(axes, series, scale, unit, title):
        """Time history (first axis) and spectrum (second) of `series[i]` at the picked cases."""
        for i in sel:
            axes[0].plot(t_ms, series[i] * scale, lw=0.8, label=f"{og[i]:+.0f} g")
            f, a = amplitude_spectrum(series[i], fs)
            axes[1].plot(f, a * scale, lw=0.8, label=f"{og[i]:+.0f} g")
        f, a = amplitude_spectrum(series[sel[-1]], fs)
        _label(axes[1], f, a, fs, model, scale, fmax)
        axes[0].set(xlabel="time in window (ms)", ylabel=unit, title=title)
        axes[1].set(xlabel="frequency (Hz)", ylabel=f"amplitude ({unit.split('(')[-1]}",
                    title=f"{title}: spectrum", xlim=(0, fmax))
        axes[0].legend(fontsize=7)

    def vs_g(ax, keys, scale, unit, title, labels=None):
        for j, k in enumerate(keys):
            ax.plot(og, S[k] * scale, "o-", ms=3, label=labels[j] if labels else k)
        ax.set(xlabel="overload a_e (g)", ylabel=unit, title=title)
        ax.legend(fontsize=7)

    # 1. vibration displacement at the power input / output nodes
    fig, ax = plt.subplots(2, 3, figsize=(15, 7), constrained_layout=True)
    hist_spec(ax[0, :2], R.input_disp[:, :, 0], UM, "u_x (µm)", "power input node, x")
    hist_spec(ax[1, :2], R.output_disp[:, :, 0], UM, "u_x (µm)", "power output node, x")
    vs_g(ax[0, 2], ["input_disp_x_mean", "output_disp_x_mean"], UM, "µm", "mean x displacement",
         ["input node", "output node"])
    vs_g(ax[1, 2], ["input_disp_x_p2p", "output_disp_x_p2p"], UM, "µm",
         "x fluctuation range (peak-to-peak)", ["input node", "output node"])
    figs["displacement"] = fig

    # 2. centre-distance offset
    fig, ax = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    vs_g(ax[0], ["center_distance_offset_mean", "center_distance_offset_rms"], UM, "Δa (µm)",
         "centre-distance offset vs overload", ["mean", "RMS"])
    for i in sel:
        ax[1].plot(t_ms, R.mesh["center_distance_offset"][i] * UM, lw=0.8, label=f"{og[i]:+.0f} g")
    ax[1].set(xlabel="time in window (ms)", ylabel="Δa (µm)", title="Δa(t)")
    ax[1].legend(fontsize=7)
    figs["center_distance"] = fig

    # 3. mesh stiffness
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    vs_g(ax[0], ["mesh_stiffness_mean"], 1e-9, "k_m (N/µm)", "mean mesh stiffness", ["mean"])
    vs_g(ax[1], ["mesh_stiffness_fm_amp", "mesh_stiffness_2fm_amp", "mesh_stiffness_3fm_amp"],
         1e-6, "amplitude (N/mm)", "k_m harmonics", ["f_m", "2 f_m", "3 f_m"])
    for i in sel:
        ax[2].plot(t_ms, R.mesh["stiffness"][i] * 1e-9, lw=0.8, label=f"{og[i]:+.0f} g")
    ax[2].set(xlabel="time in window (ms)", ylabel="k_m (N/µm)", title="k_m(t)",
              xlim=(0, 4e3 / model.f_mesh))
    ax[2].legend(fontsize=7)
    figs["mesh_stiffness"] = fig

    # 4. transmission error: static e(t) and dynamic δ(t)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    hist_spec(ax[0], R.mesh["dte"], UM, "δ (µm)", "dynamic TE (δ along the LoA)")
    ax[1, 0].plot(t_ms, R.mesh["ste"][sel[0]] * UM, lw=0.8, color="k", label="static TE e(t)")
    ax[1, 0].set(xlabel="time in window (ms)", ylabel="e (µm)", title="static TE (all overloads)")
    ax1 = ax[1, 1]
    vs_g(ax1, ["dte_mean"], UM, "µm", "dynamic TE vs overload", ["mean δ"])
    ax2 = ax1.twinx()
    ax2.plot(og, S["dte_std"] * UM, "s--", ms=3, color="C1", label="RMS (about mean)")
    ax2.plot(og, S["dte_fm_amp"] * UM, "^--", ms=3, color="C2", label="f_m amplitude")
    ax2.set_ylabel("µm (fluctuation)")
    ax2.legend(fontsize=7, loc="lower right")
    figs["transmission_error"] = fig

    # 5. backlash
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    hist_spec(ax[:2], R.mesh["backlash"], UM, "b (µm)", "backlash half gap b(t)")
    ax[1].set_xlim(0, 5 * model.f_shaft1 + 10)
    vs_g(ax[2], ["backlash_mean"], UM, "b (µm)", "mean backlash half gap", ["mean b"])
    figs["backlash"] = fig

    # 6. bearing loads
    fig, ax = plt.subplots(2, 3, figsize=(15, 7), constrained_layout=True)
    for c, a_ in zip(("x", "y", "z", "radial"), ax.flat):
        vs_g(a_, [f"bearing{i}_{c}_mean" for i in range(1, 5)], 1e-3, "kN",
             f"bearing load {c} (mean)", [f"bearing {i}" for i in range(1, 5)])
    vs_g(ax[1, 1], [f"bearing{i}_angle_deg" for i in range(1, 5)], 1.0, "deg",
         "angle of the mean radial load", [f"bearing {i}" for i in range(1, 5)])
    vs_g(ax[1, 2], [f"bearing{i}_radial_p2p" for i in range(1, 5)], 1.0, "N",
         "radial load peak-to-peak", [f"bearing {i}" for i in range(1, 5)])
    for i in range(4):
        ax[1, 2].plot(og, extras["bearing_radial_rms"][:, i], "x:", color=f"C{i}", ms=4)
    ax[1, 2].set_title("radial load p2p (o) and RMS about mean (x)")
    figs["bearing_loads"] = fig

    # 7. mesh force
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    vs_g(ax[0], ["mesh_force_radial_std", "mesh_force_axial_std", "mesh_force_tangential_std"],
         1.0, "N", "mesh force RMS (about mean)", ["radial", "axial", "tangential"])
    ax[1].plot(og, S["mesh_force_radial_p2p"], "o-", ms=3, label="radial")
    ax[1].plot(og, S["mesh_force_axial_p2p"], "o-", ms=3, label="axial")
    ax[1].plot(og, extras["mesh_force_tangential_p2p"], "o-", ms=3, label="tangential")
    ax[1].set(xlabel="overload a_e (g)", ylabel="N", title="mesh force peak-to-peak")
    ax[1].legend(fontsize=7)
    for i in sel:
        ax[2].plot(t_ms, R.mesh["force_normal"][i] * 1e-3, lw=0.8, label=f"{og[i]:+.0f} g")
    ax[2].set(xlabel="time in window (ms)", ylabel="F_n (kN)", title="normal mesh force",
              xlim=(0, 8e3 / model.f_mesh))
    ax[2].legend(fontsize=7)
    figs["mesh_force"] = fig

    # 8. contact stress
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    vs_g(ax[0], ["contact_stress_mean"], 1e-6, "MPa", "Hertzian stress, mean", ["mean"])
    vs_g(ax[1], ["contact_stress_std", "contact_stress_fm_amp"], 1e-6, "MPa",
         "Hertzian stress fluctuation", ["RMS (about mean)", "f_m amplitude"])
    for i in sel:
        ax[2].plot(t_ms, R.mesh["contact_stress"][i] * 1e-6, lw=0.8, label=f"{og[i]:+.0f} g")
    ax[2].set(xlabel="time in window (ms)", ylabel="σ_H (MPa)", title="σ_H(t)",
              xlim=(0, 4e3 / model.f_mesh))
    ax[2].legend(fontsize=7)
    figs["contact_stress"] = fig

    # 9. casing acceleration (the accelerometer quantity, for completeness)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    hist_spec(ax, R.accel_measurement[:, :, 0], 1.0, "a_x (m/s²)", "casing measurement node, x")
    figs["casing_acceleration"] = fig
    return figs


# ---------------------------------------------------------------------------------- analysis


def shaft_mass(case) -> float:
    """Total mass of the two gear shafts from the case data (segments + disks), kg."""
    m = 0.0
    for s in (case.driving_shaft, case.driven_shaft):
        rho = s.material.rho
        m += sum(rho * math.pi / 4 * (g.d_outer**2 - g.d_inner**2) * g.length for g in s.segments)
        m += sum(d.mass for d in s.disks)
    return m


def _extras(sw, model, case) -> dict[str, np.ndarray]:
    """docs/outputs.md quantities beyond the summary metrics, and the bearing force balance."""
    R = jax.tree_util.tree_map(np.asarray, sw.responses)
    og = np.asarray(sw.overload_g)
    F = R.bearing_loads  # (n, T, 4, 6)
    radial = np.hypot(F[..., 0], F[..., 1])
    ts = R.ts[0]
    fs = 1.0 / (ts[1] - ts[0])
    f, a_ste = amplitude_spectrum(R.mesh["ste"], fs)
    f, a_b = amplitude_spectrum(R.mesh["backlash"], fs)

    def line(a, f0):
        return a[:, int(np.argmin(np.abs(f - f0)))]

    m = shaft_mass(case)
    sum_x = F[..., 0].sum(axis=-1).mean(axis=-1)
    sum_y = F[..., 1].sum(axis=-1).mean(axis=-1)
    return {
        "overload_g": og,
        "bearing_radial_rms": np.sqrt(np.mean((radial - radial.mean(1, keepdims=True)) ** 2, 1)),
        "bearing_x_rms": F[..., 0].std(axis=1),
        "bearing_y_rms": F[..., 1].std(axis=1),
        "mesh_force_tangential_p2p": np.ptp(R.mesh["force_tangential"], axis=1),
        "mesh_force_normal_mean": R.mesh["force_normal"].mean(axis=1),
        "ste_fm_amp": line(a_ste, model.f_mesh),
        "backlash_fs1_amp": line(a_b, model.f_shaft1),
        # Σ of the four bearings' mean loads vs the shafts' d'Alembert load −m (a_e, g):
        # the mesh force is internal to the two shafts (sign convention of docs/conventions.md)
        "bearing_sum_x": sum_x,
        "bearing_sum_y": sum_y,
        "inertia_x": -m * og * jg.G0,
        "inertia_y": np.full_like(og, -m * jg.G0),
    }


def _markdown_table(sw, extras) -> str:
    S = {k: np.asarray(v) for k, v in sw.summary.items()}
    og = np.asarray(sw.overload_g)
    cols = [
        ("a_e (g)", og, 1.0, "{:+.0f}"),
        ("Δa mean (µm)", S["center_distance_offset_mean"], UM, "{:.2f}"),
        ("k_m mean (N/µm)", S["mesh_stiffness_mean"], 1e-9, "{:.4f}"),
        ("k_m f_m (N/µm)", S["mesh_stiffness_fm_amp"], 1e-9, "{:.4f}"),
        ("δ mean (µm)", S["dte_mean"], UM, "{:.2f}"),
        ("δ f_m (µm)", S["dte_fm_amp"], UM, "{:.3f}"),
        ("b mean (µm)", S["backlash_mean"], UM, "{:.2f}"),
        ("F_r rms (N)", S["mesh_force_radial_std"], 1.0, "{:.1f}"),
        ("F_t rms (N)", S["mesh_force_tangential_std"], 1.0, "{:.1f}"),
        ("σ_H mean (MPa)", S["contact_stress_mean"], 1e-6, "{:.1f}"),
        ("σ_H f_m (MPa)", S["contact_stress_fm_amp"], 1e-6, "{:.2f}"),
        ("B1 radial (kN)", S["bearing1_radial_mean"], 1e-3, "{:.2f}"),
        ("B2 radial (kN)", S["bearing2_radial_mean"], 1e-3, "{:.2f}"),
        ("B3 radial (kN)", S["bearing3_radial_mean"], 1e-3, "{:.2f}"),
        ("B4 radial (kN)", S["bearing4_radial_mean"], 1e-3, "{:.2f}"),
        ("ΣF_bx + m a_e (N)", extras["bearing_sum_x"] - extras["inertia_x"], 1.0, "{:+.1f}"),
    ]
    lines = ["| " + " | ".join(c[0] for c in cols) + " |", "|" + "---|" * len(cols)]
    for i in range(len(og)):
        lines.append("| " + " | ".join(fmt.format(v[i] * s) for _, v, s, fmt in cols) + " |")
    return "\n".join(lines)


def main(
    duration: float | None = None,
    transient: float | None = None,
    out: str | pathlib.Path | None = None,
    *,
    overloads_g=OVERLOADS_G,
    casing_mesh_size: float | None = None,
    sample_rate: float | None = None,
    figures: bool = True,
    verbose: bool = True,
) -> dict:
    """Run the overload sweep and write its outputs (see the module docstring).

    **Arguments:**

    - `duration`, `transient`: kept window and discarded transient, s (default: the case's,
      0.05 s and 0.02 s).
    - `out`: output folder (default `experiments/out/overload_sweep`).
    - `overloads_g`: overloads along body x, g (default −50 … +50 in 10 g steps).
    - `casing_mesh_size`: casing solid-mesh size, m (default: the case's, 20 mm).
    - `sample_rate`: output sampling rate, Hz (default: the case's, 25.6 kHz).
    - `figures`: write the PNG figures.

    **Returns:** dict with `case`, `model`, `sweep`, `extras`, `table` (Markdown),
    `timings` (s) and `paths` (files written).
    """
    log = print if verbose else (lambda *a, **k: None)
    out = OUT if out is None else pathlib.Path(out)
    case = jg.cases.agb_linear()
    if casing_mesh_size is not None:
        case = dataclasses.replace(case, casing=dataclasses.replace(case.casing,
                                                                    mesh_size=casing_mesh_size))
    timings = {}
    t0 = time.perf_counter()
    model = jg.build(case)
    timings["build"] = time.perf_counter() - t0
    log(f"built {case.name}: {model.n_dof} DOF, {model.n_modes} Ritz modes "
        f"({timings['build']:.1f} s)")

    settings = {k: v for k, v in (("duration", duration), ("transient", transient),
                                  ("sample_rate", sample_rate)) if v is not None}
    accel_g = jnp.asarray(overloads_g, dtype=float)
    t0 = time.perf_counter()
    sw = jg.sweep(model, accel_g=accel_g, **settings)
    jax.block_until_ready(sw.summary)
    timings["sweep"] = time.perf_counter() - t0
    codes = np.asarray(getattr(sw.responses.result, "_value", sw.responses.result))
    steps = np.asarray(sw.responses.num_steps)
    log(f"sweep of {accel_g.shape[0]} overloads (one compiled program): {timings['sweep']:.1f} s, "
        f"{int(steps.max())} solver steps per case, result codes {codes.tolist()}")

    t0 = time.perf_counter()
    extras = _extras(sw, model, case)
    rows = jio.summary_rows(sw.summary, sw.overload_g)
    ds = jio.sweep_to_xarray(sw, case=case)
    for k, v in extras.items():
        if k == "overload_g":
            continue
        dims = ("overload_g",) if v.ndim == 1 else ("overload_g", "bearing")
        unit = "m" if k.startswith(("ste", "backlash")) else "N"
        ds[k] = (dims, v, {"units": unit, "long_name": f"{k} (experiments/overload_sweep.py)"})
    figs = _figures(sw, model, extras) if figures else {}
    paths = jio.write_results(out, rows=rows, dataset=ds, figures=figs)
    for f in figs.values():
        plt.close(f)
    extra_csv = out / "extras.csv"
    names = [k for k in extras if k != "overload_g"]
    with open(extra_csv, "w", encoding="utf-8") as fh:
        hdr = ["overload_g"]
        for k in names:
            hdr += [f"{k}{i + 1}" for i in range(4)] if extras[k].ndim == 2 else [k]
        fh.write(",".join(hdr) + "\n")
        for i, g in enumerate(extras["overload_g"]):
            vals = [repr(float(g))]
            for k in names:
                v = extras[k][i]
                vals += [repr(float(x)) for x in np.atleast_1d(v)]
            fh.write(",".join(vals) + "\n")
    paths.append(extra_csv)
    table = _markdown_table(sw, extras)
    (out / "table.md").write_text(table + "\n", encoding="utf-8")
    paths.append(out / "table.md")
    timings["outputs"] = time.perf_counter() - t0
    log(table)
    log(f"wrote {len(paths)} files to {out} (outputs {timings['outputs']:.1f} s)")
    return {"case": case, "model": model, "sweep": sw, "extras": extras, "table": table, "timings": timings,
                "paths": paths}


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
