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
    """The `study` command's own options (SPEC.toml, --float32, --distributed)."""
    p.add_argument("spec", metavar="SPEC.toml", help="the study specification")
    p.add_argument("--float32", action="store_true",
                   help="run in float32 (not recommended: see docs/scale-out.md)")
    p.add_argument("--distributed", action="store_true",
                   help="one of several processes (jax.distributed from the environment: "
                        "JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES and JAX_PROCESS_ID, or "
                        "Slurm's); process 0 writes the store and reports")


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


def initialize_distributed() -> None:
    """`jax.distributed.initialize` from the environment, for `--distributed`.

    JAX itself reads `JAX_COORDINATOR_ADDRESS` (host:port of process 0) and detects Slurm
    and Open MPI; `JAX_NUM_PROCESSES` and `JAX_PROCESS_ID` (read here) give the rest without
    a cluster manager. The CPU collectives use Gloo (GPUs use NCCL).

    **Raises:** `ValueError` (one line naming the variable) for a malformed variable.
    """
    import os

    import jax

    kw = {}
    for var, arg in (("JAX_NUM_PROCESSES", "num_processes"), ("JAX_PROCESS_ID", "process_id")):
        if var in os.environ:
            try:
                kw[arg] = int(os.environ[var])
            except ValueError:
                raise ValueError(f"{var}={os.environ[var]!r} must be an integer") from None
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(**kw)


def run(args: argparse.Namespace) -> int:
    """Run the `study` subcommand; returns the exit code."""
    import jax

    if getattr(args, "distributed", False):
        try:
            initialize_distributed()
        except ValueError as e:
            print(f"jaxgear: error: {_one_line(e)}", file=sys.stderr)
            return EXIT_INPUT
    jax.config.update("jax_enable_x64", True)  # the build needs float64 (--float32: after it)
    from .study import read_spec, report

    quiet = getattr(args, "quiet", False) or jax.process_index() != 0
    try:
        spec = read_spec(args.spec)
        result = spec.run(progress=not quiet, float32=getattr(args, "float32", False))
    except ValueError as e:
        if getattr(args, "debug", False):
            raise
        print(f"jaxgear: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("jaxgear: interrupted; finished chunks are kept, run the same command again to "
              "resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result is None:  # a process other than 0 of a distributed study: process 0 reports
        return EXIT_OK
    metrics = list(result.metrics)
    print(report(result, metrics[: min(len(metrics), 6)] if spec.metrics is None else metrics))
    if not quiet:
        print(f"results in {spec.store}", file=sys.stderr)
    if result.failed.size == result.status.shape[0]:
        print("jaxgear: error: every case failed (see status and solver_result in the store)",
              file=sys.stderr)
        return EXIT_SOLVER
    return EXIT_OK
