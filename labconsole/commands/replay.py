"""``labconsole replay FILE.mcap``: step or scrub through a recorded trial in the console's panes."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    """Add the ``replay`` command (CLI plug-in, docs/contracts.md)."""
    p = subparsers.add_parser(
        "replay", help="replay an MCAP recording in the console (step, scrub, play)",
        description="Open a recorded trial in the console's run-screen panes. Keys: right/left next/previous step, "
                    ". and , one event, space play/pause, [ ] speed, home/end, click the timeline. F2 opens the "
                    "Memory screen on --memory. See docs/console.md.")
    p.add_argument("recording", metavar="FILE.mcap", help="a recording written by labconsole run --record")
    p.add_argument("--memory", metavar="PATH", default=os.environ.get("LABCONSOLE_MEMORY"),
                   help="experience bank for the Memory screen, opened read-only (default $LABCONSOLE_MEMORY)")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    path = Path(args.recording)
    if not path.is_file():
        print(f"labconsole replay: {path}: no such file (record one with labconsole run --record runs/)", file=sys.stderr)
        return 2
    problem = unreadable(path)
    if problem:
        print(f"labconsole replay: {problem}", file=sys.stderr)
        return 1
    from labconsole.app import run_replay

    return run_replay(str(path), memory=args.memory)


def unreadable(path: Path) -> str | None:
    """Why ``path`` cannot be replayed (not MCAP, an event that does not decode or fit its schema,
    no event readable), or None. Checked before the console opens, on every event and through the
    same fold the replay screen uses, so a bad file gives an error and a non-zero exit, never a
    console that fails later."""
    from labconsole.app.model import TrialModel
    from recordings import RecordingError, read_events

    model, count = TrialModel(), 0
    try:
        for event in read_events(path):  # decoded and checked against this code's schemas
            count += 1
            try:
                model.apply(event)
            except (TypeError, ValueError, KeyError, AttributeError) as exc:
                return f"{path}: {event.get('type')} event seq {event.get('seq')} cannot be shown ({type(exc).__name__}: {exc})"
    except RecordingError as exc:
        from recordings.text import printable

        return printable(str(exc), limit=4000)
    if count == 0:
        return (f"{path}: no event could be read from it (damaged from the start?); "
                f"`labconsole recordings check {path}` says what is wrong")
    return None
