"""What every `jaxgear` subcommand module shares: the one-line error and the exit codes.

Kept apart from :mod:`jaxgear.cli` so that the subcommand modules (`jaxgear._cli_modes`, …)
need not import the command line's main module, which imports them.
"""

from __future__ import annotations

import math

__all__ = ["EXIT_INPUT", "EXIT_SOLVER", "CLIError", "expand_range"]

EXIT_INPUT = 2
EXIT_SOLVER = 3


class CLIError(Exception):
    """A user-facing error: printed as one line, exit code `code`."""

    def __init__(self, message: str, code: int = EXIT_INPUT):
        super().__init__(message)
        self.code = code


def expand_range(text: str, option: str, *, unit: str, step_unit: str, count: str,
                 max_n: int) -> list[float] | None:
    """The values of `start:stop:step` (stop inclusive), or None when `text` holds no colon
    (a comma-separated list, for the caller to read).

    Raises `ValueError` for a malformed range (the caller says what it expected) and a
    one-line :class:`CLIError` naming `option` for a step that does not lead from start to
    stop or more than `max_n` values (`count`: what they are, e.g. ``"cases"``).
    """
    if ":" not in text:
        return None
    parts = text.split(":")
    if len(parts) != 3:
        raise ValueError
    a, b, step = (float(p) for p in parts)
    if not all(math.isfinite(v) for v in (a, b, step)) or step == 0:
        raise ValueError
    if (b - a) / step < -1e-9:
        raise CLIError(f"{option} {text!r}: the step {step:g}{step_unit} does not lead from "
                       f"{a:g} to {b:g} {unit}")
    n = math.floor((b - a) / step + 1e-9) + 1
    if n > max_n:
        raise CLIError(f"{option} {text!r}: {n} {count} (at most {max_n})")
    return [a + i * step for i in range(n)]
