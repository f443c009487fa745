"""What every command does with an error the user can act on: one line on stderr, exit 1.

Exit codes shared by the commands (docs/console.md): 0 done, 1 an error the message explains
(a file that is not a bank or recording, a bank held by another process, a damaged file),
2 a usage error (a bad argument or goal value), 130 interrupted; ``run`` adds 3 for a trial that
ran to its end without reaching its goal.
"""

from __future__ import annotations

import argparse
import functools
import re
import sys
from typing import Callable

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_GOAL_NOT_REACHED = 3


def usage(parser: argparse.ArgumentParser) -> int:
    """A command group called without its sub-command: show its help, exit 2."""
    parser.print_help(sys.stderr)
    return 2


_LOCK_PID = re.compile(r"Conflicting lock is held in (?P<prog>\S.*?) \(PID (?P<pid>\d+)\)")
_BANK_PATH = re.compile(r'file "(?P<path>[^"]+)"')


def explain_bank_error(message: str, path: str | None = None) -> str:
    """A bank error as advice: who holds a locked bank and what to do, what a damaged one needs.

    ``message`` is the BankError's (or DuckDB's) text; ``path`` the bank file when known.
    """
    lock = _LOCK_PID.search(message)
    if path is None:
        m = _BANK_PATH.search(message)
        path = m.group("path") if m else "the bank"
    if lock or "lock" in message.lower() and "conflicting" in message.lower():
        who = f"process {lock.group('pid')} ({lock.group('prog')})" if lock else "another process"
        return (f"{path} is in use by {who}: DuckDB lets one process at a time open a bank for writing. "
                f"Wait for that process to finish (or stop it), give this run a bank of its own (--memory OTHER.duckdb), "
                f"or read it with `labconsole sql` / `labconsole memory stats`, which query a copy. "
                f"To copy it by hand, copy {path} together with {path}.wal (the .wal holds commits not yet in the .duckdb).")
    if "not a valid DuckDB database" in message:
        return (f"{path} is not an experience bank (not a DuckDB database file). "
                "Give --memory the path of a bank (.duckdb), or a new path to create one there.")
    if "checksum" in message.lower() or "Corrupt database" in message or "Could not read enough bytes" in message:
        return (f"{path} is damaged ({message.strip()}). Nothing was written to it. "
                "Restore it from a copy (the .duckdb and its .wal together), or give --memory a new path to start a fresh bank.")
    return message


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
