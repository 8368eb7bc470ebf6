"""The root of companiond's own errors: one base class every layer may raise and ``cli`` reports.

:class:`CompaniondError` carries the process exit code it should end a command with (2: the input
was wrong, e.g. a config or a scenario; 1: the work itself failed) and the lines an operator reads.
``companiond.cli.main`` prints them once, on stderr, and exits with that code; nothing below the CLI
prints an error of its own.
"""

from __future__ import annotations

from collections.abc import Sequence

EXIT_USAGE = 2  # the input was wrong (config, scenario, arguments)
EXIT_FAILURE = 1  # the work failed (a flight, a device, a subprocess)


class CompaniondError(Exception):
    """An error an operator can act on: ``lines`` say what is wrong, ``exit_code`` how to exit."""

    exit_code: int = EXIT_FAILURE
    names_its_subject: bool = False  # lines start with their subject ("<file>: ..."): no prefix

    def __init__(self, message: str = "", *, lines: Sequence[str] | None = None) -> None:
        self.lines: list[str] = list(lines) if lines is not None else [message]
        super().__init__(message or "\n".join(self.lines))

    def report_lines(self) -> list[str]:
        """The lines ``cli.main`` prints, each a complete sentence naming its subject."""
        return self.lines


class UsageError(CompaniondError):
    """Bad input from the operator (arguments, files): exit 2."""

    exit_code = EXIT_USAGE
