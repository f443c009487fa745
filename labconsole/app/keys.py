"""Every key binding of the console, by scope, with the keymap applied (help screen, docs, tests)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from textual.binding import Binding


@dataclass(frozen=True)
class KeyRow:
    scope: str
    id: str
    keys: str
    description: str
    tooltip: str


def binding_sources() -> list[tuple[str, Any]]:
    """(scope, class) for each class that declares BINDINGS."""
    from labconsole.app.app import LabConsoleApp
    from labconsole.app.screens.edit import EditModal
    from labconsole.app.screens.help import HelpScreen
    from labconsole.app.screens.memory import MemoryScreen
    from labconsole.app.screens.new_trial import NewTrialScreen
    from labconsole.app.screens.open_recording import OpenRecordingScreen
    from labconsole.app.screens.replay import ReplayScreen
    from labconsole.app.screens.rule_editor import RuleEditor
    from labconsole.app.screens.run import RunScreen
    from labconsole.app.screens.veto import VetoModal

    return [
        ("everywhere", LabConsoleApp), ("run", RunScreen), ("memory", MemoryScreen), ("replay", ReplayScreen),
        ("veto", VetoModal), ("edit", EditModal), ("rule", RuleEditor), ("new trial", NewTrialScreen),
        ("open recording", OpenRecordingScreen), ("help", HelpScreen),
    ]


def key_rows(keymap: dict[str, str] | None = None) -> list[KeyRow]:
    """All bindings with an id, with ``keymap`` (binding id -> keys) applied."""
    keymap = keymap or {}
    rows = []
    for scope, cls in binding_sources():
        for b in cls.__dict__.get("BINDINGS", []):
            if not isinstance(b, Binding) or b.id is None:
                continue
            rows.append(KeyRow(scope, b.id, keymap.get(b.id, b.key), b.description, b.tooltip))
    return rows
