"""The status bar: task, method, policy, lab time, speed, approval mode, and what the trial waits for."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static


class StatusBar(Static):
    """One line of ``label value`` pairs; the state on the right (RUNNING, WAITING FOR YOU, ...)."""

    COMPONENT_CLASSES = {"status--label", "status--state"}
    DEFAULT_CSS = """
    StatusBar { height: 1; background: $panel; color: $foreground; padding: 0 1; }
    StatusBar > .status--label { color: $text-muted; }
    StatusBar > .status--state { color: $background; background: $accent; text-style: bold; }
    """

    def show(self, fields: list[tuple[str, Any]], state: str = "") -> None:
        label = self.get_component_rich_style("status--label")
        text = Text(no_wrap=True, overflow="ellipsis")
        for i, (name, value) in enumerate(fields):
            if i:
                text.append(" | ", label)
            if name:
                text.append(f"{name} ", label)
            text.append(str(value))
        if state:
            text.append("  ")
            text.append(f" {state} ", self.get_component_rich_style("status--state"))
        self.update(text)
