"""Expected failures of the ``comets`` command, and the exit codes they map to.

A command raises one of these for anything a user can cause (bad usage, unreadable or garbage
input, an unreachable router, an existing file where a folder is needed). The top-level handler in
:mod:`deploy.cli` prints one line, ``comets <command>: <message>``, on stderr and exits with the
error's code; a traceback is shown only with ``comets --debug``.
"""

from __future__ import annotations

#: Exit code for bad usage or bad input (argparse uses the same).
EXIT_USAGE = 2
#: Exit code for a failure at run time (the input was fine, the work could not be done).
EXIT_FAILURE = 1


class CommandError(Exception):
    """An expected failure with a one-line message and the exit code it maps to."""

    exit_code: int = EXIT_FAILURE

    def __init__(self, message: str, exit_code: int | None = None) -> None:
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


class UsageError(CommandError):
    """Bad usage or bad input: a wrong option, a malformed or unreadable file (exit 2)."""

    exit_code = EXIT_USAGE


class RunFailure(CommandError):
    """The input was fine but the work failed: no router, no inliers, a node died (exit 1)."""

    exit_code = EXIT_FAILURE
