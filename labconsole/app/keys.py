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


def key_rows(sources: list[tuple[str, Any]], keymap: dict[str, str] | None = None) -> list[KeyRow]:
    """All bindings with an id of ``sources`` ((scope, class) pairs, ``LabConsoleApp.binding_sources()``),
    with ``keymap`` (binding id -> keys) applied."""
    keymap = keymap or {}
    rows = []
    for scope, cls in sources:
        for b in cls.__dict__.get("BINDINGS", []):
            if not isinstance(b, Binding) or b.id is None:
                continue
            rows.append(KeyRow(scope, b.id, keymap.get(b.id, b.key), b.description, b.tooltip))
    return rows
