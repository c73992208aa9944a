"""The `jaxgear` command: run a case, sweep overloads, list the built-in cases.

    jaxgear run   [CASE.toml | builtin-name] [--overload G | --load-factor NX,NY,NZ] [--out DIR]
    jaxgear sweep [CASE.toml | builtin-name] [--overloads -50:50:10] [--out DIR]
    jaxgear cases [--save DIR]

With no CASE the built-in accessory-gearbox case (`agb`) runs. Settings come from the case's
`[settings]` table; `--duration`, `--transient` (s), `--sample-rate` (Hz) and `--mesh-size`
(mm, box casings) override them. Outputs (`summary.csv`, `results.nc`, PNG figures; see
docs/outputs.md) are written to a temporary folder and moved into `--out` (default `out/`)
only when all are written; what an earlier run wrote there is removed first. Every error ends
with exit code 2 (bad input) or 3 (solver failure or a state outside the model's validity)
and one line on stderr naming the file or case, the field or quantity and the problem;
`--debug` shows the traceback instead.

`--version` and `--help` answer without importing JAX: this module imports only the standard
library at import time. The computing commands enable float64 and JAX's persistent
compilation cache (:func:`jaxgear.io.enable_compilation_cache`) here, at the entry point.

Subcommands are registered in :data:`SUBCOMMANDS` (a list of :class:`Subcommand`); a feature
module adds its command by appending one entry (its `add_arguments` and `run` functions
import what they need lazily).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import math
import pathlib
import sys
import time
import warnings
from collections.abc import Callable

from . import _cli_mission, _cli_modes, _cli_study
from ._cli_base import EXIT_INPUT, EXIT_SOLVER, CLIError, expand_range

__all__ = [
    "EXIT_INPUT",
    "EXIT_SOLVER",
    "SUBCOMMANDS",
    "CLIError",
    "Subcommand",
    "build_model",
    "main",
    "parse_load_factor",
    "parse_overloads",
    "prepare_case",
]

_MAX_CASES = 1001


def parse_overloads(text: str) -> list[float]:
    """`start:stop:step` (g, stop inclusive) or a comma-separated list of overloads in g."""
    try:
        vals = expand_range(text, "--overloads", unit="g", step_unit=" g", count="cases",
                            max_n=_MAX_CASES)
        if vals is not None:
            return vals
        vals = [float(p) for p in text.split(",") if p.strip()]
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError
        return vals
    except ValueError:
        raise CLIError(f"--overloads {text!r}: expected start:stop:step in g (e.g. -50:50:10) "
                       "or a comma-separated list of overloads") from None


# ------------------------------------------------------------------------------ arguments


@dataclasses.dataclass(frozen=True)
class Subcommand:
    """A `jaxgear` subcommand.

    - `name`, `help`, `description`: as shown by `--help`.
    - `add_arguments`: adds the command's own options to its parser (no heavy imports).
    - `run`: `args -> exit code`; raise :class:`CLIError` for one-line failures.
    - `parents`: shared option groups, from `"case"` (CASE, --out and the settings
      overrides) and `"common"` (--quiet, --debug).
    - `computes`: the command uses JAX: float64 and the compilation cache are enabled and
      jaxgear warnings are printed once, before `run`.
    """

    name: str
    help: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    parents: tuple[str, ...] = ("case", "common")
    computes: bool = True


def _parent_parsers() -> dict[str, argparse.ArgumentParser]:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", action="store_true", help="no progress output")
    common.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    solve = argparse.ArgumentParser(add_help=False)
    solve.add_argument("case", nargs="?", default="agb", metavar="CASE",
                       help="a case file (.toml) or a built-in case name (default: agb)")
    solve.add_argument("--out", default="out", metavar="DIR",
                       help="output folder (default: out); files an earlier jaxgear run wrote "
                       "there are replaced, other files are kept")
    solve.add_argument("--duration", type=float, metavar="S",
                       help="kept window in s (default: the case's settings.duration_s)")
    solve.add_argument("--transient", type=float, metavar="S",
                       help="discarded transient in s (default: settings.transient_s)")
    solve.add_argument("--sample-rate", type=float, metavar="HZ",
                       help="output sampling rate in Hz (default: settings.sample_rate_Hz)")
    solve.add_argument("--mesh-size", type=float, metavar="MM",
                       help="element size of a box casing in mm (default: casing.mesh_size_mm)")
    return {"common": common, "case": solve}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="jaxgear",
        description="Differentiable gear-transmission dynamics under aircraft maneuvers.",
        epilog="Run 'jaxgear COMMAND --help' for the options of a command.",
    )
    p.add_argument("--version", action="version", version=f"jaxgear {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    parents = _parent_parsers()
    for c in SUBCOMMANDS:
        sp = sub.add_parser(c.name, parents=[parents[k] for k in c.parents], help=c.help,
                            description=c.description)
        c.add_arguments(sp)
    return p


def _run_arguments(r: argparse.ArgumentParser) -> None:
    g = r.add_mutually_exclusive_group()
    g.add_argument("--overload", type=float, default=None, metavar="G",
                   help="overload along body x in g, on top of gravity: 0 is 1 g level flight "
                   "(default: 0)")
    g.add_argument("--load-factor", default=None, metavar="NX,NY,NZ",
                   help="maneuver acceleration as a body-frame vector in g, on top of gravity "
                   "(e.g. 0,0,5: 5 g along body z); --overload G is --load-factor G,0,0")


def _sweep_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("--overloads", default="-50:50:10", metavar="START:STOP:STEP",
                   help="overloads in g, stop inclusive, or a list a,b,c (default: -50:50:10)")


def _cases_arguments(c: argparse.ArgumentParser) -> None:
    c.add_argument("--save", metavar="DIR", help="write every built-in case as DIR/NAME.toml")


def parse_load_factor(text: str) -> tuple[float, float, float]:
    """`nx,ny,nz` in g (body frame) -> a 3-tuple of finite floats."""
    try:
        vals = tuple(float(v) for v in text.split(","))
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise ValueError
    except ValueError:
        raise CLIError(f"--load-factor {text!r}: expected three numbers nx,ny,nz in g "
                       "(body frame, e.g. 0,0,5)") from None
    return vals  # type: ignore[return-value]


def _version() -> str:
    from . import __version__

    return __version__


def _fix_negative_values(argv: list[str]) -> list[str]:
    """Let `--overloads -50:50:10` and `--overload -5` through argparse (values starting '-')."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if (a in ("--overloads", "--overload", "--load-factor", "--rpm", "--campbell")
                and i + 1 < len(argv)
                and argv[i + 1].startswith("-")):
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
    if spec in cases.TRAINS and not path.is_file():  # a built-in gear train
        return cases.TRAINS[spec](), f"built-in gear train {spec!r}", pathlib.Path.cwd()
    if not path.exists():
        raise CLIError(f"{spec}: no such case file, and not a built-in case "
                       f"(built-in cases: {', '.join(sorted(cases.BUILTIN))})")
    if path.is_dir():
        raise CLIError(f"{spec}: is a folder, expected a case file (.toml)")
    import tomllib

    from .casefile import load_train

    try:  # a gear-train file (docs/gear-trains.md) has meshes; load_case reports bad TOML
        with open(path, "rb") as fh:
            is_train = "meshes" in tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        is_train = False
    try:
        if is_train:
            return load_train(path), str(path), path.absolute().parent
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
    except (Exception, SystemExit) as e:  # noqa: BLE001 -- any reader failure is a bad file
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
        # name the option the user typed, with the value as typed (mesh size in mm)
        flags = {"duration": ("--duration", args.duration),
                 "transient": ("--transient", args.transient),
                 "sample_rate": ("--sample-rate", args.sample_rate),
                 "mesh_size": ("--mesh-size", args.mesh_size)}
        if e.field in flags and e.expected:
            flag, typed = flags[e.field]
            raise CLIError(f"{source}: {flag} {typed:g}: {e.expected}") from None
        raise CLIError(f"{source}: command-line override: {e}") from None
    return case


def _one_line(e: BaseException | str) -> str:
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


def _table(rows: list[dict[str, float]], bearing_names: list[str]) -> str:
    """A compact summary table in engineering units (bearings by the case's names; with
    rolling bearings, the shortest L10h of any bearing as the last column)."""
    cols = [("overload", "g", "overload_g", 1.0)]
    cols += [(f"{n} rad", "kN", f"bearing{i}_radial_mean", 1e-3)
             for i, n in enumerate(bearing_names, 1)]
    cols += [
        ("Δa mean", "µm", "center_distance_offset_mean", 1e6),
        ("k_m mean", "N/µm", "mesh_stiffness_mean", 1e-6),
        ("DTE std", "µm", "dte_std", 1e6),
        ("F_n mean", "kN", "mesh_force_normal_mean", 1e-3),
        ("σH mean", "MPa", "contact_stress_mean", 1e-6),
        ("acc rms", "g", "casing_accel_x_rms", 1.0 / 9.80665),
    ]
    lives = [k for k in (rows[0] if rows else {}) if k.endswith("_L10h")]
    if lives:  # rolling bearings: the shortest ISO 281 life of any bearing
        cols.append(("L10h min", "h", "L10h_min", 1.0))
        rows = [{**r, "L10h_min": min(r[k] for k in lives)} for r in rows]
    head = [f"{c[0]} [{c[1]}]" for c in cols]
    body = [[f"{r[c[2]] * c[3]:.4g}" for c in cols] for r in rows]
    w = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w[i]) for i, h in enumerate(head))]
    lines += ["  ".join(v.rjust(w[i]) for i, v in enumerate(b)) for b in body]
    return "\n".join(lines)


# ------------------------------------------------------------------------------- validity


def _mesh_m_n(case) -> float:
    if hasattr(case, "meshes"):  # a gear train: its first (input) mesh
        return float(case.meshes[0].pair.module_n)
    return float(case.gear_pair.module_n)


def check_result(res, labels: list[str], source: str, case) -> None:
    """Raise a one-line :class:`CLIError` (exit 3) if any case of `res` failed or left the model.

    The one place where the CLI judges a result (the coordinator may switch it to the core's
    result helper). In this order, the first that applies names the cause: a finite sample
    outside the validity ranges of the mesh model (centre-distance offset within the stiffness
    fit range ±0.06 m_n; mesh stiffness, contact length and backlash not negative), then a
    non-finite static equilibrium, then the solver's result code, then any non-finite value.

    **Arguments:**

    - `res`: a :class:`jaxgear.Response`, batched or not.
    - `labels`: one label per case ("overload 10 g", "load factor (0, 0, 5) g").
    - `source`: the case's label (file name or built-in name).
    - `case`: the :class:`jaxgear.Case` (for the module and max_steps in the messages).
    """
    import jax
    import numpy as np

    from .results import RESULTS, result_message

    def code_of(item):  # the integer behind a result item (public API: its one leaf)
        return np.asarray(jax.tree_util.tree_leaves(item)[0])

    codes = np.atleast_1d(code_of(res.result))
    n = codes.shape[0]

    def per_case(x):
        return np.asarray(x, dtype=float).reshape(n, -1)

    why: list[str | None] = [None] * n
    m_n = _mesh_m_n(case)
    da_max = 0.06 * m_n
    mesh = {k: per_case(v) for k, v in res.mesh.items()}
    # 1. a quantity outside its range while still finite: the cause, whatever happened after
    for i in range(n):
        da = mesh["center_distance_offset"][i]
        da = np.where(np.isfinite(da), da, 0.0)
        j = int(np.argmax(np.abs(da)))
        if abs(da[j]) > da_max:
            why[i] = (f"the centre-distance offset Δa reached {da[j] * 1e6:.4g} µm, outside "
                      f"the mesh-stiffness fit range ±0.06 m_n = ±{da_max * 1e6:.4g} µm")
            continue
        for key, what, unit, fac in (("stiffness", "mesh stiffness", "N/µm", 1e-6),
                                     ("contact_length", "contact length", "mm", 1e3),
                                     ("backlash", "backlash half gap", "µm", 1e6)):
            x = mesh[key][i]
            lo = float(np.min(np.where(np.isfinite(x), x, 0.0)))
            if lo < 0.0:
                why[i] = f"the {what} became negative ({lo * fac:.4g} {unit})"
                break
    # 2. a non-finite static equilibrium: the load itself is beyond the model
    for i in np.flatnonzero(~np.all(np.isfinite(per_case(res.q_static)), axis=-1)):
        if why[i] is None:
            why[i] = "the static equilibrium became non-finite: the load left the model's range"
    # 3. the solver's own result code (samples a failed solve did not reach are non-finite)
    for i in range(n):
        if why[i] is not None:
            continue
        if codes[i] == int(code_of(RESULTS.max_steps_reached)):
            why[i] = (f"the step limit settings.max_steps = {case.settings.max_steps} was "
                      "reached; raise max_steps in [settings] or shorten the duration")
        elif codes[i] != int(code_of(RESULTS.successful)):
            one = jax.tree_util.tree_map(lambda v, i=i: np.asarray(v).reshape(-1)[i],
                                         res.result)
            why[i] = _one_line(result_message(one) or "")
    # 4. any other non-finite value: name the first quantity
    leaves = {"state": res.q, "velocity": res.qdot, "bearing loads": res.bearing_loads,
              "casing acceleration": res.accel_measurement,
              **{f"mesh {k.replace('_', ' ')}": v for k, v in res.mesh.items()}}
    for name, x in leaves.items():
        for i in np.flatnonzero(~np.all(np.isfinite(per_case(x)), axis=-1)):
            if why[i] is None:
                why[i] = f"the {name} became non-finite: the state left the model's range"
    bad = [i for i in range(n) if why[i] is not None]
    if bad:
        where = ", ".join(labels[j] for j in bad[:5]) + (" ..." if len(bad) > 5 else "")
        raise CLIError(f"{source}: solver failure at {where}: {why[bad[0]]}", EXIT_SOLVER)


def _solve_errors(source: str, what: str):
    """Turn a runtime error raised inside the solve into one line (exit 3)."""
    import equinox as eqx
    import jax

    @contextlib.contextmanager
    def guard():
        try:
            yield
        except (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError, FloatingPointError) as e:
            raise CLIError(f"{source}: solver failure at {what}: the state left the model's "
                           f"range: {_runtime_message(e)}", EXIT_SOLVER) from None

    return guard()


def _runtime_message(e: BaseException) -> str:
    """The message of a runtime error raised inside jit, without the stacks around it."""
    import re

    text = str(e)
    m = re.search(r"EquinoxRuntimeError: (.*?)(?:\n\s*-{5,}|$)", text, re.DOTALL)
    if m:
        return _one_line(m.group(1))
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[0] if lines else type(e).__name__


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


def prepare_case(args, n_stages: int):
    """For a case-based subcommand: `(case, source label, output folder, progress stages)`
    from `args.case` and the settings overrides (one-line :class:`CLIError` on bad input)."""
    return _prepare(args, n_stages)


def build_model(case, source: str, stages):
    """Build `case` as the `run` command does (one-line :class:`CLIError` on a bad case)."""
    return _build(case, source, stages)


def _setup_jax() -> None:
    """Float64 and the persistent compilation cache, for the computing commands only.

    Also `EQX_ON_ERROR=nan` unless the user set it: JAX does not write programs that hold host
    callbacks (which `eqx.error_if` uses to raise) to its persistent cache, so with raising
    checks inside the solve every run would recompile it. The checks then give NaN, which
    :func:`check_result` turns into the one-line failure (exit 3).
    """
    import os

    os.environ.setdefault("EQX_ON_ERROR", "nan")
    import jax

    jax.config.update("jax_enable_x64", True)
    from .io import enable_compilation_cache

    enable_compilation_cache()


def _progress(args) -> bool:
    """A progress bar only on a terminal: in logs it would be carriage-return noise."""
    return not args.quiet and sys.stderr.isatty()


def _build(case, source, stages):
    from ._build import build
    from .case import CaseError

    stages.start(f"building the model of {source}")
    try:
        model = build(case)
    except (CaseError, ValueError) as e:
        msg = _one_line(e)
        raise CLIError(msg if msg.startswith(source) else f"{source}: {msg}") from None
    stages.done(f"({model.n_dof} DOF, {model.n_modes} modes)")
    return model


def _bearing_names(case) -> list[str]:
    return [b.name for b in case.bearings]


def _level_flight(load_factor_g: tuple[float, float, float]):
    """The level-flight maneuver for a body-frame load factor (g) on top of gravity."""
    import jax.numpy as jnp

    from .maneuver import LevelFlight
    from .units import G0

    nx, ny, nz = load_factor_g
    if ny == 0.0 and nz == 0.0:
        return LevelFlight(accel=nx * G0)  # the reference study's overload: the scalar form
    return LevelFlight(accel=jnp.asarray(load_factor_g, dtype=float) * G0)


def _cmd_run(args) -> int:
    n = None
    if args.load_factor is not None:
        n = parse_load_factor(args.load_factor)
    elif args.overload is not None:
        g = args.overload
        if not math.isfinite(g):
            raise CLIError(f"--overload {g!r}: expected a finite number of g")
        n = (g, 0.0, 0.0)
    case, source, out, stages = _prepare(args, 4)
    if n is None:  # neither option: the case's own [operating] load_factor_g (default 0, 0, 0)
        from .units import G0

        n = tuple(float(a) / G0 for a in case.operating.load_factor)
    if n[1] == 0.0 and n[2] == 0.0:
        what = f"overload {n[0]:g} g"
    else:
        what = f"load factor ({n[0]:g}, {n[1]:g}, {n[2]:g}) g"
    model = _build(case, source, stages)
    from . import io, plot
    from .metrics import model_bearing_names, summarize
    from .solve import simulate

    stages.start(f"simulating {case.name} at {what} (compiles on first use)")
    st = case.settings
    with _solve_errors(source, what):
        res = simulate(model, _level_flight(n), throw=False, progress=_progress(args),
                       duration=st.duration, transient=st.transient, sample_rate=st.sample_rate)
        check_result(res, [what], source, case)
    stages.done(f"({int(res.num_steps)} steps)")
    stages.start("summarising and drawing figures")
    # with the model: the life metrics of its rolling bearings too (bearing{i}_L10h, ...)
    summary = summarize(res, model, bearing_names=model_bearing_names(model))
    rows = io.summary_rows(summary, [n[0]])
    ds = io.response_to_xarray(res, case=case, overload_g=n[0], summary=summary)
    ds.attrs["load_factor_g"] = list(n)
    figs = plot.run_figures(res, title=case.name, bearing_names=_bearing_names(case))
    stages.done()
    return _write_and_report(out, rows, ds, figs, stages, args, case)


def _write_and_report(out, rows, ds, figs, stages, args, case) -> int:
    """Write the results atomically, print the summary table and where the files went."""
    from . import io

    stages.start(f"writing {out}/")
    try:
        io.write_results(out, rows=rows, dataset=ds, figures=figs)
    except ValueError as e:
        raise CLIError(f"--out {out}: {_one_line(e)}") from None
    stages.done()
    print(_table(rows, _bearing_names(case)))
    if not args.quiet:
        files = ["summary.csv", "results.nc", *(f + ".png" for f in figs)]
        print(f"results in {out}/ ({', '.join(files)})", file=sys.stderr)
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
    labels = [f"overload {g:g} g" for g in overloads]
    with _solve_errors(source, f"overloads {args.overloads}"):
        sw = sweep(model, accel_g=jnp.asarray(overloads), throw=False, progress=_progress(args),
                   duration=st.duration, transient=st.transient, sample_rate=st.sample_rate)
        check_result(sw.responses, labels, source, case)
    stages.done()
    stages.start("summarising and drawing figures")
    sw = _with_life_metrics(sw, model)
    rows = io.summary_rows(sw.summary, sw.overload_g)
    ds = sw.to_xarray(case=case)
    figs = plot.sweep_figures(sw, title=case.name, bearing_names=_bearing_names(case))
    stages.done()
    return _write_and_report(out, rows, ds, figs, stages, args, case)


def _with_life_metrics(sw, model):
    """`sw` with the life metrics of `model`'s rolling bearings added to its summary, per case
    (`jaxgear.life_metrics` of each kept response; the same values as
    `jaxgear.summarize(response, model)`); unchanged for a model without rolling bearings."""
    import dataclasses

    import equinox as eqx

    from .life import life_metrics

    if sw.responses is None:
        return sw
    life = eqx.filter_vmap(lambda r: life_metrics(model, r))(sw.responses)
    if not life:
        return sw
    return dataclasses.replace(sw, summary={**sw.summary, **life})


#: the project's documentation page for each section of the model description
_DOC_PAGES = {"1": "conventions.md", "2": "casing.md", "2.1": "shafts.md", "3": "gear-mesh.md",
              "4": "bearings.md", "5": "maneuvers.md", "6": "equations.md", "7": "outputs.md",
              "8": "index.md"}


def docs_references(text: str) -> str:
    """Point references to the specification's sections ("docs/reference-cases.md#a-accessory-gearbox-stage") at docs/<page>.md."""
    import re

    def page(m: re.Match) -> str:
        sec = m.group(1)
        key = sec if sec in _DOC_PAGES else sec.split(".")[0].rstrip("ABCDEFGH")
        return f"docs/{_DOC_PAGES.get(key, 'index.md')}"

    text = re.sub(r"MODEL\.md\s*§\s*([0-9][0-9.]*[A-Z]?)", page, text)
    return re.sub(r"(MODEL|DESIGN)\.md", "docs/index.md", text)


def _cmd_cases(args) -> int:
    from . import cases
    from .casefile import save_case

    width = max(map(len, cases.BUILTIN))
    for name in sorted(cases.BUILTIN):
        c = cases.get(name)
        print(f"{name:{width}s} {docs_references(c.description)}")
    if args.save:
        d = pathlib.Path(args.save)
        d.mkdir(parents=True, exist_ok=True)
        for name in sorted(cases.BUILTIN):
            save_case(cases.get(name), d / f"{name}.toml")
        if not args.quiet:
            print(f"wrote {', '.join(str(d / (n + '.toml')) for n in sorted(cases.BUILTIN))}",
                  file=sys.stderr)
    return 0


#: The subcommands, in `--help` order. A feature module provides `add_arguments(parser)` and
#: `run(args) -> int` (and keeps its heavy imports inside `run`); it is listed here.
SUBCOMMANDS: list[Subcommand] = [
    Subcommand("run", "simulate one level-flight case",
               "Simulate one level-flight case (an overload along body x, or a load-factor "
               "vector) and write summary.csv, results.nc and figures.", _run_arguments,
               _cmd_run),
    Subcommand("sweep", "sweep level-flight overloads",
               "Simulate a range of level-flight overloads in one vectorised program and write "
               "summary.csv, results.nc and figures.", _sweep_arguments, _cmd_sweep),
    Subcommand("cases", "list the built-in cases",
               "List the built-in cases; --save writes them as case files.", _cases_arguments,
               _cmd_cases, parents=("common",), computes=False),
    # the study sets its own precision (--float32) and imports JAX inside `run`
    Subcommand("study", _cli_study.HELP, _cli_study.DESCRIPTION, _cli_study.add_arguments,
               _cli_study.run, parents=("common",), computes=False),
    Subcommand("mission", _cli_mission.HELP, _cli_mission.DESCRIPTION,
               _cli_mission.add_arguments, _cli_mission.run, parents=("common",)),
    Subcommand("modes", _cli_modes.MODES_HELP, _cli_modes.MODES_DESCRIPTION,
               _cli_modes.modes_arguments,
               functools.partial(_cli_modes.run_modes, prepare_case=prepare_case,
                                 build_model=build_model)),
    Subcommand("speed-sweep", _cli_modes.SWEEP_HELP, _cli_modes.SWEEP_DESCRIPTION,
               _cli_modes.sweep_arguments,
               functools.partial(_cli_modes.run_sweep, prepare_case=prepare_case,
                                 build_model=build_model)),
]


@contextlib.contextmanager
def _warnings_once():
    """Print each distinct jaxgear warning once, as one line `jaxgear: warning: ...`.

    Other warnings go to the previous handler unchanged. (Imports jaxgear.metrics, hence JAX:
    only for the commands that compute.)
    """
    from .metrics import JaxgearWarning

    seen: set[str] = set()
    with warnings.catch_warnings():
        previous = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if not issubclass(category, JaxgearWarning):
                return previous(message, category, filename, lineno, file, line)
            text = " ".join(str(message).split())
            if text not in seen:
                seen.add(text)
                print(f"jaxgear: warning: {text}", file=sys.stderr, flush=True)

        warnings.showwarning = show
        warnings.filterwarnings("always", category=JaxgearWarning)  # each is seen by `show`
        yield


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `jaxgear` console script; returns (and exits with) the exit code."""
    argv = _fix_negative_values(list(sys.argv[1:] if argv is None else argv))
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_INPUT
    cmd = next(c for c in SUBCOMMANDS if c.name == args.command)
    try:
        import matplotlib

        matplotlib.use("Agg")
        if not cmd.computes:
            return cmd.run(args)
        _setup_jax()
        with _warnings_once():
            return cmd.run(args)
    except CLIError as e:
        if getattr(args, "debug", False):
            raise
        print(f"jaxgear: error: {_one_line(e)}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("jaxgear: interrupted (no output written)", file=sys.stderr)
        return 130
    except Exception as e:  # anything unforeseen still ends in one line without --debug
        if getattr(args, "debug", False):
            raise
        print(f"jaxgear: error: {type(e).__name__}: {_one_line(e)} (run with --debug for the "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
