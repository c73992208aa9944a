"""What every `jaxgear` subcommand module shares: the one-line error and the exit codes.

Kept apart from :mod:`jaxgear.cli` so that the subcommand modules (`jaxgear._cli_modes`, …)
need not import the command line's main module, which imports them.
"""

from __future__ import annotations

__all__ = ["EXIT_INPUT", "EXIT_SOLVER", "CLIError"]

EXIT_INPUT = 2
EXIT_SOLVER = 3


class CLIError(Exception):
    """A user-facing error: printed as one line, exit code `code`."""

    def __init__(self, message: str, code: int = EXIT_INPUT):
        super().__init__(message)
        self.code = code
