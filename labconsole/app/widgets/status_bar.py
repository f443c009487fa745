"""The status bar: what the trial waits for, then task, method, policy, lab time, speed, approval mode."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static


class StatusBar(Static):
    """One line: the state (RUNNING, WAITING FOR YOU, ...), then ``label value`` pairs."""

    COMPONENT_CLASSES = {"status--label", "status--state"}
    DEFAULT_CSS = """
    StatusBar { height: 1; background: $panel; color: $foreground; padding: 0 1; }
    StatusBar > .status--label { color: $text-muted; }
    StatusBar > .status--state { color: $background; background: $accent; text-style: bold; }
    """

    def show(self, fields: list[tuple[str, Any]], state: str = "") -> None:
        label = self.get_component_rich_style("status--label")
        text = Text(no_wrap=True, overflow="ellipsis")
        if state:
            # First, so a narrow terminal cuts the details, never what the trial waits for.
            text.append(f" {state} ", self.get_component_rich_style("status--state"))
            text.append("  ")
        for i, (name, value) in enumerate(fields):
            if i:
                text.append(" | ", label)
            if name:
                text.append(f"{name} ", label)
            text.append(str(value))
        self.update(text, layout=False)  # one line, always: no layout pass per event
