"""`jaxgear study SPEC.toml`: run or resume a sampled study (docs/scale-out.md).

Wired into `jaxgear.cli` as a subcommand: `add_parser(subparsers)` adds it, `run(args)`
executes it and returns the exit code (0 done, 2 bad input — one line naming the file and the
key —, 3 every case failed, 130 interrupted: run the same command again to resume).
"""

from __future__ import annotations

import argparse
import sys

EXIT_OK, EXIT_INPUT, EXIT_SOLVER, EXIT_INTERRUPTED = 0, 2, 3, 130


HELP = "run or resume a sampled (Monte Carlo / Latin-hypercube) study"
DESCRIPTION = ("Sample the parameters of SPEC.toml, simulate every case at every overload "
               "chunk by chunk and write the summaries to the store named in the spec (netCDF); "
               "an interrupted study resumes where it stopped when run again.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `study` command's own options (SPEC.toml, --float32)."""
    p.add_argument("spec", metavar="SPEC.toml", help="the study specification")
    p.add_argument("--float32", action="store_true",
                   help="run in float32 (not recommended: see docs/scale-out.md)")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `study` subcommand to an `argparse` subparsers object; returns its parser."""
    p = subparsers.add_parser("study", help=HELP, description=DESCRIPTION)
    add_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    p.set_defaults(func=run)
    return p


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def run(args: argparse.Namespace) -> int:
    """Run the `study` subcommand; returns the exit code."""
    import jax

    jax.config.update("jax_enable_x64", not getattr(args, "float32", False))
    from .study import read_spec, report

    quiet = getattr(args, "quiet", False)
    try:
        spec = read_spec(args.spec)
        result = spec.run(progress=not quiet)
    except ValueError as e:
        if getattr(args, "debug", False):
            raise
        print(f"jaxgear: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("jaxgear: interrupted; finished chunks are kept, run the same command again to "
              "resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    metrics = list(result.metrics)
    print(report(result, metrics[: min(len(metrics), 6)] if spec.metrics is None else metrics))
    if not quiet:
        print(f"results in {spec.store}", file=sys.stderr)
    if result.failed.size == result.status.shape[0]:
        print("jaxgear: error: every case failed (see status and solver_result in the store)",
              file=sys.stderr)
        return EXIT_SOLVER
    return EXIT_OK
