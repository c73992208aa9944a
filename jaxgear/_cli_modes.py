"""`jaxgear modes CASE` and `jaxgear speed-sweep CASE` (docs/modes.md, docs/steady-state.md).

Wired into `jaxgear.cli` as two subcommands. Only the standard library is imported here at
import time (`jaxgear --help` does not import JAX). Bad input (speeds that are empty,
non-finite, not positive, or a range crossing zero) is one line on stderr naming the option,
exit code 2, before anything is computed or written. Outputs are written to a temporary
folder and moved into `--out` only when all are written.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import pathlib
import shutil
import sys
import tempfile

MODES_HELP = "natural frequencies, mode shapes, energy fractions and a Campbell diagram"
MODES_DESCRIPTION = ("Linearise the model (a gear pair or a gear train) at its static state and "
                     "write modes.csv (frequencies, whirl, energy fractions per part, with a "
                     "units row), modes.nc (with the shapes), campbell.nc, campbell.png and "
                     "mode_energy.png (docs/modes.md).")
SWEEP_HELP = "periodic steady states over a range of input speeds (both directions)"
SWEEP_DESCRIPTION = ("Solve the periodic steady state at each speed by shooting, continuing from "
                     "the previous speed, sweeping up and/or down, and write speed_sweep.csv "
                     "(with a units row), speed_sweep.nc and speed_sweep.png "
                     "(docs/steady-state.md).")

from ._cli_base import CLIError, expand_range

_MAX_SPEEDS = 2001


def parse_speeds(text: str, option: str = "--rpm") -> list[float]:
    """`start:stop:step` (r/min, stop inclusive) or a comma-separated list of speeds.

    Raises a one-line `CLIError` naming `option` for an empty list, a non-finite or
    non-positive speed, or a range that crosses zero.
    """
    text = text.strip()
    try:
        vals = expand_range(text, option, unit="r/min", step_unit="", count="speeds",
                            max_n=_MAX_SPEEDS)
        if vals is None:
            vals = [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise CLIError(f"{option} {text!r}: expected start:stop:step in r/min (e.g. "
                       "500:10000:50) or a comma-separated list of speeds") from None
    if not vals:
        raise CLIError(f"{option} {text!r}: no speeds given")
    for v in vals:
        if not math.isfinite(v):
            raise CLIError(f"{option} {text!r}: speed {v!r} is not finite")
    if min(vals) <= 0:
        if max(vals) > 0:
            raise CLIError(f"{option} {text!r}: the speeds cross zero ({min(vals):g} to "
                           f"{max(vals):g} r/min); every speed must be > 0")
        raise CLIError(f"{option} {text!r}: speed {min(vals):g} r/min must be > 0")
    return vals


def modes_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rpm", default=None, metavar="RPM",
                   help="input speed of the mode table in r/min (default: the case's speed)")
    p.add_argument("--campbell", default=None, metavar="START:STOP:STEP",
                   help="speeds of the Campbell diagram in r/min (default: 0.2 to 2 times the "
                   "case's speed, 19 speeds)")
    p.add_argument("--max-frequency", type=float, default=None, metavar="HZ",
                   help="modes up to this frequency in Hz (default: settings.cutoff_frequency_Hz)")


def sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rpm", default="500:10000:250", metavar="START:STOP:STEP",
                   help="input speeds in r/min, stop inclusive, or a list a,b,c "
                   "(default: 500:10000:250)")
    p.add_argument("--direction", choices=("up", "down", "both"), default="both",
                   help="sweep direction(s) (default: both, overlaid in the figure)")
    p.add_argument("--runouts", choices=("drop", "keep"), default="drop",
                   help="drop the runouts for a mesh-periodic steady state (default), or keep "
                   "them (the period is then the hunting-tooth period; see "
                   "docs/steady-state.md#periods)")
    p.add_argument("--overload", type=float, default=0.0, metavar="G",
                   help="level-flight overload along body x in g, on top of gravity (default 0)")


def _write(out: pathlib.Path, tables: dict, datasets: dict, figures: dict) -> list[str]:
    """All files into a temporary folder, then moved into `out` (all or nothing)."""
    parent = out.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))
    try:
        for name, (header, units, rows) in tables.items():
            with open(tmp / name, "w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                w.writerow(units)
                for r in rows:
                    w.writerow([r[h] if isinstance(r[h], str) else repr(r[h]) for h in header])
        for name, ds in datasets.items():
            ds.to_netcdf(tmp / name, engine="h5netcdf")
        for name, fig in figures.items():
            fig.savefig(tmp / f"{name}.png", dpi=110)
        names = sorted(p.name for p in tmp.iterdir())
        out.mkdir(parents=True, exist_ok=True)
        for n in names:
            os.replace(tmp / n, out / n)
        tmp.rmdir()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return names


def _check_out(args):
    out = pathlib.Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {args.out}: exists and is not a folder")
    return out


def run_modes(args: argparse.Namespace, *, prepare_case, build_model) -> int:
    """The `modes` subcommand; returns the exit code. `prepare_case`, `build_model`: the
    command line's case preparation and build (:mod:`jaxgear.cli` passes its own)."""
    rpm = None
    if args.rpm is not None:
        rpm = parse_speeds(args.rpm, "--rpm")
        if len(rpm) != 1:
            raise CLIError(f"--rpm {args.rpm!r}: give one speed for the mode table (the Campbell "
                           "diagram takes --campbell)")
        rpm = rpm[0]
    camp = parse_speeds(args.campbell, "--campbell") if args.campbell is not None else None
    if args.max_frequency is not None and not (math.isfinite(args.max_frequency)
                                               and args.max_frequency > 0):
        raise CLIError(f"--max-frequency {args.max_frequency!r}: must be a finite number of Hz > 0")
    _check_out(args)
    case, source, out, stages = prepare_case(args, 3)
    model = build_model(case, source, stages)
    import numpy as np

    from .modes import campbell, campbell_data, modes
    from .units import RPM

    fmax = args.max_frequency or float(case.settings.cutoff_frequency)
    base_rpm = float(model.speed) / RPM if rpm is None else rpm
    stages.start(f"modes of {case.name} at {base_rpm:g} r/min")
    try:
        md = modes(model, base_rpm * RPM, max_frequency=fmax)
        camp = camp if camp is not None else list(np.linspace(0.2, 2.0, 19) * base_rpm)
        cd = campbell_data(model, camp, max_frequency=fmax)
    except ValueError as e:
        raise CLIError(f"{source}: {' '.join(str(e).split())}", 3) from None
    stages.done(f"({len(md)} modes up to {fmax:g} Hz)")
    stages.start(f"writing {out}/")
    rows = md.table()
    header = list(rows[0]) if rows else ["mode", "frequency_Hz"]
    units = ["1" if h != "frequency_Hz" else "Hz" for h in header]
    units = [("-" if h in ("whirl", "whirl_shaft", "strain_dominant", "kinetic_dominant")
              else u) for h, u in zip(header, units)]
    figs = {"campbell": campbell(model, camp, data=cd), "mode_energy": _energy_figure(md)}
    ds = md.to_xarray()
    ds.attrs["case"] = case.name
    dc = cd.to_xarray()
    dc.attrs["case"] = case.name
    names = _write(out, {"modes.csv": (header, units, rows)}, {"modes.nc": ds, "campbell.nc": dc},
                   figs)
    stages.done()
    print(f"{'mode':>4} {'f [Hz]':>10} {'whirl':>8} {'of shaft':>10}  dominant strain / kinetic")
    for r in rows:
        print(f"{r['mode']:>4} {r['frequency_Hz']:>10.2f} {r['whirl']:>8} "
              f"{r['whirl_shaft']:>10}  {r['strain_dominant']} / {r['kinetic_dominant']}")
    if cd.crossings and not args.quiet:
        print(f"{len(cd.crossings)} crossings of order lines with modes (campbell.png)",
              file=sys.stderr)
    if not args.quiet:
        print(f"results in {out}/ ({', '.join(names)})", file=sys.stderr)
    return 0


def _energy_figure(md):
    import matplotlib.pyplot as plt
    import numpy as np

    k = len(md)
    fig, ax = plt.subplots(figsize=(max(6, 0.35 * k + 3), 4.5), layout="constrained")
    bottom = np.zeros(k)
    x = np.arange(1, k + 1)
    for j, p in enumerate(md.parts):
        v = np.clip(md.strain_fraction[:, j], 0.0, None)
        if np.max(v, initial=0.0) < 0.01:
            continue
        ax.bar(x, v, bottom=bottom, label=p, color=f"C{j % 10}")
        bottom += v
    ax.set_xticks(x, [f"{i}\n{f:.0f}" for i, f in zip(x, md.frequency)], fontsize=6)
    ax.set_xlabel("mode / frequency [Hz]")
    ax.set_ylabel("strain energy fraction [1]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    ax.set_title(f"strain energy per part at {md.rpm:g} r/min")
    return fig


def run_sweep(args: argparse.Namespace, *, prepare_case, build_model) -> int:
    """The `speed-sweep` subcommand; returns the exit code (`prepare_case`, `build_model`: as
    for :func:`run_modes`)."""
    speeds = parse_speeds(args.rpm, "--rpm")
    if not math.isfinite(args.overload):
        raise CLIError(f"--overload {args.overload!r}: expected a finite number of g")
    _check_out(args)
    case, source, out, stages = prepare_case(args, 2 + (2 if args.direction == "both" else 1))
    model = build_model(case, source, stages)
    from .maneuver import LevelFlight
    from .steady import METRIC_UNITS, speed_sweep, sweep_figure
    from .units import G0

    man = LevelFlight(accel=args.overload * G0)
    dirs = ("up", "down") if args.direction == "both" else (args.direction,)
    sweeps = []
    for d in dirs:
        stages.start(f"sweeping {case.name} {d}, {len(speeds)} speeds (compiles on first use)")
        try:
            sw = speed_sweep(model, speeds, man, direction=d, runouts=args.runouts)
        except ValueError as e:
            raise CLIError(f"{source}: {' '.join(str(e).split())}") from None
        stages.done(f"({int(sw.converged.sum())}/{len(speeds)} converged, "
                    f"{int(sw.jumped.sum())} jumps)")
        for rpm, why in sw.failures:
            print(f"jaxgear: warning: speed-sweep {d}: {rpm:g} r/min failed: {why}",
                  file=sys.stderr)
        sweeps.append(sw)
    if not any(sw.converged.any() for sw in sweeps):
        raise CLIError(f"{source}: speed-sweep: no speed converged", 3)
    stages.start(f"writing {out}/")
    keys = list(sweeps[0].metrics)
    header = ["direction", "rpm", *keys, "stable", "converged", "max_floquet_multiplier",
              "jumped"]

    def unit(k):
        return next((u for s, u in METRIC_UNITS.items() if k.endswith(s)), "1")

    units = ["-", "r/min", *(unit(k) for k in keys), "1", "1", "1", "1"]
    rows = []
    for sw in sweeps:
        for i, r in enumerate(sw.rpm):
            row = {"direction": sw.direction, "rpm": float(r),
                   **{k: float(sw.metrics[k][i]) for k in keys},
                   "stable": int(sw.stable[i]), "converged": int(sw.converged[i]),
                   "max_floquet_multiplier": float(sw.max_multiplier[i]),
                   "jumped": int(sw.jumped[i])}
            rows.append(row)
    import xarray as xr

    ds = xr.concat([sw.to_xarray().expand_dims(direction=[sw.direction]) for sw in sweeps],
                   dim="direction", join="outer")
    ds.attrs["case"] = case.name
    fig = sweep_figure(sweeps, title=f"{case.name}: steady state against speed")
    names = _write(out, {"speed_sweep.csv": (header, units, rows)}, {"speed_sweep.nc": ds},
                   {"speed_sweep": fig})
    stages.done()
    if not args.quiet:
        print(f"results in {out}/ ({', '.join(names)})", file=sys.stderr)
    return 0
