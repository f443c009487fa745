"""``labconsole``: the command line. Without a sub-command it opens the console on a pH trial."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Sequence

import labconsole.commands as commands_pkg
from labconsole import __version__

DESCRIPTION = """LabEvolver lab console: a safety-gated lab agent that learns from its own execution,
running against an embedded MuJoCo + PHREEQC lab. Run without a command to open the console on
a pH 5.0 trial; `labconsole run --headless --json` runs one trial without the UI."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="labconsole", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"labconsole {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    # Every module in labconsole/commands registers its own sub-command: adding a command never
    # edits this file.
    for info in sorted(pkgutil.iter_modules(commands_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands_pkg.__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv:
        # The main job: the console on the embedded lab, learning across runs in the default bank.
        from labconsole.commands._checks import default_bank_argv

        argv = ["run", *default_bank_argv()]
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our stdout left (`| head`): not an error worth a word.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:  # the last guard: a user's mistake never ends in a traceback
        from labconsole.commands._errors import EXIT_ERROR, user_error_message

        message = user_error_message(exc, args)
        if message is None:
            raise  # a bug: keep its traceback for the report
        print(f"labconsole {args.command}: error: {message}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    raise SystemExit(main())
