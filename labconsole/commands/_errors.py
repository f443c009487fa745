"""What every command does with an error the user can act on: one line on stderr, exit 1.

Exit codes shared by the commands (docs/console.md): 0 done, 1 an error the message explains
(a file that is not a bank or recording, a bank held by another process, a damaged file),
2 a usage error (a bad argument or goal value), 130 interrupted; ``run`` adds 3 for a trial that
ran to its end without reaching its goal.
"""

from __future__ import annotations

import argparse
import functools
import sys
from typing import Callable

from labconsole.bank_advice import explain_bank_error

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_GOAL_NOT_REACHED = 3


def usage(parser: argparse.ArgumentParser) -> int:
    """A command group called without its sub-command: show its help, exit 2."""
    parser.print_help(sys.stderr)
    return 2


def guarded(*errors: Callable[[], type[BaseException]]) -> Callable[[Callable[[argparse.Namespace], int]], Callable[[argparse.Namespace], int]]:
    """Turn the given error types (and OSError) into ``error: ...`` on stderr and exit status 1.

    Each argument returns an exception type, so a package is imported only when a command runs.
    """

    def wrap(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        @functools.wraps(fn)
        def run(args: argparse.Namespace) -> int:
            types = tuple(e() for e in errors)
            try:
                return fn(args)
            except types as exc:
                message = explain_bank_error(str(exc), getattr(args, 'memory', None))
                print(f"error: {user_error_message(exc, args) if type(exc).__name__ == 'RecordingError' else message}", file=sys.stderr)
                return 1
            except BrokenPipeError:
                raise  # the reader of stdout left: labconsole.cli ends quietly
            except OSError as exc:
                print(f"error: {exc.filename}: {exc.strerror}" if exc.filename else f"error: {exc.strerror or exc}", file=sys.stderr)
                return 1

        return run

    return wrap


def user_error_message(exc: BaseException, args: argparse.Namespace | None = None) -> str | None:
    """The one-line message for an error a user can act on, or None for a bug (keep its traceback).

    Used by ``labconsole.cli.main`` as the last guard of every command: bank, recording and
    DuckDB errors and failed file operations never reach the user as a traceback.
    """
    memory = getattr(args, "memory", None) if args is not None else None
    name = type(exc).__name__
    module = type(exc).__module__ or ""
    if name == "BankError" or module.startswith(("duckdb", "_duckdb")):
        return explain_bank_error(str(exc), memory)
    if name == "RecordingError":
        from recordings.text import printable

        return printable(str(exc), limit=4000)  # names from the file: no raw control characters
    if name == "GoalError":
        return str(exc)
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror or exc}"
    if isinstance(exc, MemoryError):
        return "out of memory (the input is too large for this command)"
    return None


def _recording_error() -> type[BaseException]:
    from recordings import RecordingError

    return RecordingError


def _bank_error() -> type[BaseException]:
    from memory import BankError

    return BankError


recording_errors = guarded(_recording_error)
bank_errors = guarded(_bank_error)
__all__ = ["usage", "guarded", "recording_errors", "bank_errors", "explain_bank_error", "user_error_message",
           "EXIT_ERROR", "EXIT_USAGE", "EXIT_GOAL_NOT_REACHED"]
