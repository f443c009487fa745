"""The status bar: what the trial waits for (or how it ended), then task, method, policy, the
model's running token total (LLM trials), lab time, speed, approval mode and bank. On a narrow terminal it leaves out the least useful fields first,
so it is never cut in the middle of a word."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static

#: Fields a narrow status bar leaves out, first to last (the goal text is in the header too).
DROP_ORDER = ("", "seed", "task", "tokens", "policy", "memory", "speed", "method", "approval")


class StatusBar(Static):
    """One line: the state (RUNNING, WAITING FOR YOU, SUCCESS ..., FAILED: ...), then ``label value`` pairs."""

    COMPONENT_CLASSES = {"status--label", "status--state", "status--success", "status--failed"}
    DEFAULT_CSS = """
    StatusBar { height: 1; background: $panel; color: $foreground; padding: 0 1; }
    StatusBar > .status--label { color: $text-muted; }
    StatusBar > .status--state { color: $background; background: $accent; text-style: bold; }
    StatusBar > .status--success { color: $background; background: $success; text-style: bold; }
    StatusBar > .status--failed { color: $background; background: $error; text-style: bold; }
    """

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self._last: tuple[list[tuple[str, Any]], str, str] = ([], "", "")
        self.shown = ""  # the plain text on screen (tests read it)

    def show(self, fields: list[tuple[str, Any]], state: str = "", outcome: str = "") -> None:
        """Draw ``state`` (or, once the trial ended, its ``outcome``) and as many fields as fit."""
        self._last = (list(fields), state, outcome)
        width = self.content_size.width or self.size.width or 10_000
        fields = list(fields)
        text = self._text(fields, state, outcome)
        for name in DROP_ORDER:
            if text.cell_len <= width:
                break
            fields = [f for f in fields if f[0] != name]
            text = self._text(fields, state, outcome)
        self.shown = text.plain
        self.update(text, layout=False)  # one line, always: no layout pass per event

    def on_resize(self) -> None:
        if self._last[0] or self._last[1] or self._last[2]:
            self.show(*self._last)

    def _text(self, fields: list[tuple[str, Any]], state: str, outcome: str) -> Text:
        label = self.get_component_rich_style("status--label")
        text = Text(no_wrap=True, overflow="ellipsis")
        badge = outcome or state
        if badge:
            # First, so a narrow terminal cuts the details, never what the trial waits for.
            kind = "success" if outcome.startswith("SUCCESS") else "failed" if outcome.startswith("FAILED") else "state"
            text.append(f" {badge} ", self.get_component_rich_style(f"status--{kind}"))
            text.append("  ")
        for i, (name, value) in enumerate(fields):
            if i:
                text.append(" | ", label)
            if name:
                text.append(f"{name} ", label)
            text.append(str(value))
        return text
