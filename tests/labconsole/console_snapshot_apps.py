"""The apps the snapshot tests photograph: deterministic by construction.

A fixed, scripted event stream (recorded once from the real lab, data/ph_trial_events.jsonl)
instead of a live trial; no user settings; steady cursors; no wall-clock timings on screen.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from console_testkit import ph_spec

from labconsole.app.app import LabConsoleApp
from labconsole.app.settings import ConsoleSettings

#: Terminal size of every snapshot (columns, rows).
SNAPSHOT_SIZE = (160, 45)


def pending_of(events: list[dict[str, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The last proposal of the stream, left waiting as a risky-mode dispense would be."""
    prop = [e for e in events if e["type"] == "proposal"][-1]
    return prop["data"]["action"], {"step": prop["step"], "intent": prop["data"]["intent"], "routed_by": "rule:ask-dispense"}


def run_screen_app(events: list[dict[str, Any]], *, pending: bool = True) -> LabConsoleApp:
    return LabConsoleApp(ph_spec(seed=2), approval="risky", settings=ConsoleSettings(), script=events,
                         script_pending=pending_of(events) if pending else None, cursor_blink=False, show_timings=False)


def memory_app(bank: Path) -> LabConsoleApp:
    return LabConsoleApp(None, settings=ConsoleSettings(), memory=str(bank), cursor_blink=False, show_timings=False)


def replay_app(recording: Path) -> LabConsoleApp:
    return LabConsoleApp(replay=recording, settings=ConsoleSettings(), cursor_blink=False, show_timings=False)
