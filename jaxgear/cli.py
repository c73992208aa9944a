"""The `jaxgear` command: run a case, sweep overloads, list the built-in cases (DESIGN.md).

    jaxgear run   [CASE.toml | builtin-name] [--overload G] [--out DIR]
    jaxgear sweep [CASE.toml | builtin-name] [--overloads -50:50:10] [--out DIR]
    jaxgear cases [--save DIR]

With no CASE the built-in accessory-gearbox case (`agb`) runs. Settings come from the case's
`[settings]` table; `--duration`, `--transient` (s), `--sample-rate` (Hz) and `--mesh-size`
(mm, box casings) override them. Outputs (`summary.csv`, `results.nc`, PNG figures) are written
to a temporary folder and moved into `--out` (default `out/`) only when all are written.
Every error ends with exit code 2 (bad input) or 3 (solver failure) and one line on stderr
naming the file, the field and the problem; `--debug` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys
import time

__all__ = ["main", "parse_overloads"]

EXIT_INPUT = 2
EXIT_SOLVER = 3
_MAX_CASES = 1001


class CLIError(Exception):
    """A user-facing error: printed as one line, exit code `code`."""

    def __init__(self, message: str, code: int = EXIT_INPUT):
        super().__init__(message)
        self.code = code


def parse_overloads(text: str) -> list[float]:
    """`start:stop:step` (g, stop inclusive) or a comma-separated list of overloads in g."""
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            start, stop, step = (float(p) for p in parts)
            if not all(math.isfinite(v) for v in (start, stop, step)) or step == 0:
                raise ValueError
            if (stop - start) / step < -1e-9:
                raise CLIError(f"--overloads {text!r}: the step {step:g} g does not lead from "
                               f"{start:g} to {stop:g} g")
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            if n > _MAX_CASES:
                raise CLIError(f"--overloads {text!r}: {n} cases (at most {_MAX_CASES})")
            return [start + i * step for i in range(n)]
        vals = [float(p) for p in text.split(",") if p.strip()]
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError
        return vals
    except ValueError:
        raise CLIError(f"--overloads {text!r}: expected start:stop:step in g (e.g. -50:50:10) "
                       "or a comma-separated list of overloads") from None


# ------------------------------------------------------------------------------ arguments


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="jaxgear",
        description="Differentiable gear-transmission dynamics under aircraft maneuvers.",
        epilog="Run 'jaxgear COMMAND --help' for the options of a command.",
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", action="store_true", help="no progress output")
    common.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    p.add_argument("--version", action="version", version=f"jaxgear {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    solve = argparse.ArgumentParser(add_help=False)
    solve.add_argument("case", nargs="?", default="agb", metavar="CASE",
                       help="a case file (.toml) or a built-in case name (default: agb)")
    solve.add_argument("--out", default="out", metavar="DIR",
                       help="output folder (default: out)")
    solve.add_argument("--duration", type=float, metavar="S",
                       help="kept window in s (default: the case's settings.duration_s)")
    solve.add_argument("--transient", type=float, metavar="S",
                       help="discarded transient in s (default: settings.transient_s)")
    solve.add_argument("--sample-rate", type=float, metavar="HZ",
                       help="output sampling rate in Hz (default: settings.sample_rate_Hz)")
    solve.add_argument("--mesh-size", type=float, metavar="MM",
                       help="element size of a box casing in mm (default: casing.mesh_size_mm)")

    r = sub.add_parser("run", parents=[solve, common], help="simulate one level-flight case",
                       description="Simulate one level-flight overload case and write "
                       "summary.csv, results.nc and figures.")
    r.add_argument("--overload", type=float, default=0.0, metavar="G",
                   help="overload along body x in g, on top of gravity (default: 0)")
    s = sub.add_parser("sweep", parents=[solve, common], help="sweep level-flight overloads",
                       description="Simulate a range of level-flight overloads in one "
                       "vectorised program and write summary.csv, results.nc and figures.")
    s.add_argument("--overloads", default="-50:50:10", metavar="START:STOP:STEP",
                   help="overloads in g, stop inclusive, or a list a,b,c (default: -50:50:10)")
    c = sub.add_parser("cases", parents=[common], help="list the built-in cases",
                       description="List the built-in cases; --save writes them as case files.")
    c.add_argument("--save", metavar="DIR", help="write every built-in case as DIR/NAME.toml")
    return p


def _version() -> str:
    from . import __version__

    return __version__


def _fix_negative_values(argv: list[str]) -> list[str]:
    """Let `--overloads -50:50:10` and `--overload -5` through argparse (values starting '-')."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in ("--overloads", "--overload") and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


# ---------------------------------------------------------------------------------- cases


def _load(spec: str):
    """(case, source label, folder for relative paths)."""
    from . import cases
    from .case import CaseError
    from .casefile import load_case

    path = pathlib.Path(spec)
    if spec in cases.BUILTIN and not path.is_file():
        return cases.get(spec), f"built-in case {spec!r}", pathlib.Path.cwd()
    if not path.exists():
        raise CLIError(f"{spec}: no such case file, and not a built-in case "
                       f"(built-in cases: {', '.join(sorted(cases.BUILTIN))})")
    if path.is_dir():
        raise CLIError(f"{spec}: is a folder, expected a case file (.toml)")
    try:
        return load_case(path), str(path), path.absolute().parent
    except CaseError as e:
        raise CLIError(str(e)) from None


def _resolve(case, base: pathlib.Path, source: str):
    """Make the casing's file paths relative to the case file's folder, and check them."""
    from .case import MatrixCasing, MeshCasing

    c = case.casing
    fields = {MeshCasing: ("path",), MatrixCasing: ("K_path", "M_path")}.get(type(c), ())
    changes = {}
    for f in fields:
        p = pathlib.Path(getattr(c, f))
        full = p if p.is_absolute() else base / p
        if not full.is_file():
            raise CLIError(f"{source}: casing.{f} = {getattr(c, f)!r}: no such file ({full})")
        changes[f] = str(full)
    if not changes:
        return case
    c = dataclasses.replace(c, **changes)
    import contextlib
    import io

    try:  # the readers print and may even sys.exit on bad files: keep them quiet
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            if isinstance(c, MeshCasing):
                import meshio

                meshio.read(c.path)
            else:
                import scipy.io

                for f in ("K_path", "M_path"):
                    scipy.io.mmread(getattr(c, f))
    except (Exception, SystemExit) as e:  # any reader failure is a bad input file
        what = "path" if isinstance(c, MeshCasing) else "K_path/M_path"
        raise CLIError(f"{source}: casing.{what}: cannot read the file: "
                       f"{type(e).__name__}: {_one_line(e)}") from None
    return dataclasses.replace(case, casing=c)


def _override(case, args, source: str):
    from .case import BoxCasing, CaseError

    st = {}
    for name, flag in (("duration", "duration"), ("transient", "transient"),
                       ("sample_rate", "sample_rate")):
        v = getattr(args, flag)
        if v is not None:
            st[name] = v
    try:
        if st:
            case = dataclasses.replace(case, settings=dataclasses.replace(case.settings, **st))
        if args.mesh_size is not None:
            if not isinstance(case.casing, BoxCasing):
                raise CLIError(f"--mesh-size: {source} has a {type(case.casing).__name__}, "
                               "--mesh-size applies to a BoxCasing only")
            case = dataclasses.replace(
                case, casing=dataclasses.replace(case.casing, mesh_size=args.mesh_size * 1e-3))
    except CaseError as e:
        raise CLIError(f"{source}: command-line override: {e}") from None
    return case


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


# ------------------------------------------------------------------------------- progress


class _Stages:
    def __init__(self, quiet: bool, n: int):
        self.quiet, self.n, self.i, self.t = quiet, n, 0, None

    def start(self, what: str):
        self.i += 1
        self.t = time.perf_counter()
        if not self.quiet:
            print(f"[{self.i}/{self.n}] {what} ...", file=sys.stderr, flush=True)

    def done(self, note: str = ""):
        if not self.quiet:
            dt = time.perf_counter() - self.t
            print(f"      done in {dt:.1f} s{(' ' + note) if note else ''}", file=sys.stderr,
                  flush=True)


def _table(rows: list[dict[str, float]]) -> str:
    """A compact summary table in engineering units."""
    cols = [
        ("overload", "g", "overload_g", 1.0),
        ("B1 rad", "kN", "bearing1_radial_mean", 1e-3),
        ("B2 rad", "kN", "bearing2_radial_mean", 1e-3),
        ("B3 rad", "kN", "bearing3_radial_mean", 1e-3),
        ("B4 rad", "kN", "bearing4_radial_mean", 1e-3),
        ("Δa mean", "µm", "center_distance_offset_mean", 1e6),
        ("k_m mean", "N/µm", "mesh_stiffness_mean", 1e-6),
        ("DTE rms", "µm", "dte_rms", 1e6),
        ("σH mean", "MPa", "contact_stress_mean", 1e-6),
        ("acc rms", "g", "casing_accel_x_rms", 1.0 / 9.80665),
    ]
    head = [f"{c[0]} [{c[1]}]" for c in cols]
    body = [[f"{r[c[2]] * c[3]:.4g}" for c in cols] for r in rows]
    w = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w[i]) for i, h in enumerate(head))]
    lines += ["  ".join(v.rjust(w[i]) for i, v in enumerate(b)) for b in body]
    return "\n".join(lines)


# ------------------------------------------------------------------------------- commands


def _prepare(args, n_stages: int):
    stages = _Stages(args.quiet, n_stages)
    case, source, base = _load(args.case)
    case = _resolve(case, base, source)
    case = _override(case, args, source)
    out = pathlib.Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {args.out}: exists and is not a folder")
    return case, source, out, stages


def _build(case, source, stages):
    import jax

    jax.config.update("jax_enable_x64", True)
    from .case import CaseError
    from ._build import build

    stages.start(f"building the model of {source}")
    try:
        model = build(case)
    except (CaseError, ValueError) as e:
        msg = _one_line(e)
        raise CLIError(msg if msg.startswith(source) else f"{source}: {msg}") from None
    stages.done(f"({model.n_dof} DOF, {model.n_modes} modes)")
    return model


def _check_solver(res, overloads, source, case):
    import diffrax as dfx
    import numpy as np

    codes = np.atleast_1d(np.asarray(getattr(res.result, "_value", res.result)))
    finite = np.atleast_1d(np.all(np.isfinite(np.asarray(res.q)).reshape(codes.shape[0], -1),
                                  axis=-1))
    bad = [i for i in range(codes.shape[0]) if codes[i] != 0 or not finite[i]]
    if not bad:
        return
    i = bad[0]
    where = ", ".join(f"{overloads[j]:g} g" for j in bad)
    if codes[i] == int(dfx.RESULTS.max_steps_reached._value):
        why = (f"the step limit settings.max_steps = {case.settings.max_steps} was reached; "
               "raise max_steps in [settings] or shorten the duration")
    elif codes[i] != 0:
        why = _one_line(dfx.RESULTS._index_to_message[int(codes[i])])
    else:
        why = "the state became non-finite (unstable model: check damping and stiffness signs)"
    raise CLIError(f"{source}: solver failure at overload {where}: {why}", EXIT_SOLVER)


def _cmd_run(args) -> int:
    case, source, out, stages = _prepare(args, 4)
    model = _build(case, source, stages)
    from . import io, plot
    from .maneuver import LevelFlight
    from .metrics import summarize
    from .solve import simulate
    from .units import G0

    stages.start(f"simulating {case.name} at {args.overload:g} g (compiles on first use)")
    st = case.settings
    res = simulate(model, LevelFlight(accel=args.overload * G0), throw=False,
                   progress=not args.quiet, duration=st.duration, transient=st.transient,
                   sample_rate=st.sample_rate)
    _check_solver(res, [args.overload], source, case)
    stages.done(f"({int(res.num_steps)} steps)")
    stages.start("summarising and drawing figures")
    rows = io.summary_rows(summarize(res), [args.overload])
    ds = io.response_to_xarray(res, case=case, overload_g=args.overload)
    figs = plot.run_figures(res, title=case.name)
    stages.done()
    return _write_and_report(out, rows, ds, figs, stages, args)


def _write_and_report(out, rows, ds, figs, stages, args) -> int:
    """Write the results atomically, print the summary table and where the files went."""
    from . import io

    stages.start(f"writing {out}/")
    io.write_results(out, rows=rows, dataset=ds, figures=figs)
    stages.done()
    print(_table(rows))
    if not args.quiet:
        print(f"results in {out}/ (summary.csv, results.nc, {', '.join(f + '.png' for f in figs)})",
              file=sys.stderr)
    return 0


def _cmd_sweep(args) -> int:
    overloads = parse_overloads(args.overloads)
    case, source, out, stages = _prepare(args, 4)
    model = _build(case, source, stages)
    import jax.numpy as jnp

    from . import io, plot
    from .sweep import sweep

    stages.start(f"simulating {len(overloads)} overload cases of {case.name} in one vectorised "
                 "program (compiles on first use)")
    st = case.settings
    sw = sweep(model, accel_g=jnp.asarray(overloads), throw=False, progress=not args.quiet,
               duration=st.duration, transient=st.transient, sample_rate=st.sample_rate)
    _check_solver(sw.responses, overloads, source, case)
    stages.done()
    stages.start("summarising and drawing figures")
    rows = io.summary_rows(sw.summary, sw.overload_g)
    ds = io.sweep_to_xarray(sw, case=case)
    figs = plot.sweep_figures(sw, title=case.name)
    stages.done()
    return _write_and_report(out, rows, ds, figs, stages, args)


def _cmd_cases(args) -> int:
    from . import cases
    from .casefile import save_case

    for name in sorted(cases.BUILTIN):
        c = cases.get(name)
        print(f"{name:16s} {c.description}")
    if args.save:
        d = pathlib.Path(args.save)
        d.mkdir(parents=True, exist_ok=True)
        for name in sorted(cases.BUILTIN):
            save_case(cases.get(name), d / f"{name}.toml")
        if not args.quiet:
            print(f"wrote {', '.join(str(d / (n + '.toml')) for n in sorted(cases.BUILTIN))}",
                  file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `jaxgear` console script; returns (and exits with) the exit code."""
    argv = _fix_negative_values(list(sys.argv[1:] if argv is None else argv))
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_INPUT
    import matplotlib

    matplotlib.use("Agg")
    cmd = {"run": _cmd_run, "sweep": _cmd_sweep, "cases": _cmd_cases}[args.command]
    try:
        return cmd(args)
    except CLIError as e:
        if args.debug:
            raise
        print(f"jaxgear: error: {_one_line(e)}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("jaxgear: interrupted (no output written)", file=sys.stderr)
        return 130
    except Exception as e:  # anything unforeseen still ends in one line without --debug
        if args.debug:
            raise
        print(f"jaxgear: error: {type(e).__name__}: {_one_line(e)} (run with --debug for the "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
