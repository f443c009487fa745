"""What every command does with an error the user can act on: one line on stderr, exit 1."""

from __future__ import annotations

import argparse
import functools
import sys
from typing import Callable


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
                print(f"error: {exc}", file=sys.stderr)
                return 1
            except OSError as exc:
                print(f"error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
                return 1

        return run

    return wrap


def _recording_error() -> type[BaseException]:
    from recordings import RecordingError

    return RecordingError


def _bank_error() -> type[BaseException]:
    from memory import BankError

    return BankError


recording_errors = guarded(_recording_error)
bank_errors = guarded(_bank_error)
__all__ = ["usage", "guarded", "recording_errors", "bank_errors"]
