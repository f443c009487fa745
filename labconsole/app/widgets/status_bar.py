"""The status bar: what the trial waits for (or how it ended), the console's latest notice, then
task, progress to the goal, method, policy, the model's running token total (LLM trials), lab
time, speed, approval mode, bank and recording. On a narrow terminal it leaves out the least
useful fields first, so it is never cut in the middle of a word; a notice (an acknowledgement
such as "approval mode: never") shows here for a few seconds instead of a toast over the screen."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.timer import Timer
from textual.widgets import Static

#: Fields a narrow status bar leaves out, first to last (the goal text is in the header too).
DROP_ORDER = ("", "seed", "task", "tokens", "policy", "rec", "memory", "speed", "method", "step", "lab time", "approval", "now")
#: Seconds a notice stays when its sender gives no timeout.
NOTICE_S = 4.0


class StatusBar(Static):
    """One line: the state (RUNNING, WAITING FOR YOU, SUCCESS ..., FAILED: ...), then ``label value`` pairs."""

    COMPONENT_CLASSES = {"status--label", "status--state", "status--success", "status--failed", "status--notice", "status--notice-warning", "status--notice-error"}
    DEFAULT_CSS = """
    StatusBar { height: 1; background: $panel; color: $foreground; padding: 0 1; }
    StatusBar > .status--label { color: $text-muted; }
    StatusBar > .status--state { color: $background; background: $accent; text-style: bold; }
    StatusBar > .status--success { color: $background; background: $success; text-style: bold; }
    StatusBar > .status--failed { color: $background; background: $error; text-style: bold; }
    StatusBar > .status--notice { color: $accent; text-style: bold; }
    StatusBar > .status--notice-warning { color: $warning; text-style: bold; }
    StatusBar > .status--notice-error { color: $error; text-style: bold; }
    """

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self._last: tuple[list[tuple[str, Any]], str, str] = ([], "", "")
        self.shown = ""  # the plain text on screen (tests read it)
        self.notice = ""
        self._notice_style = "status--notice"
        self._notice_timer: Timer | None = None

    def note(self, text: str, severity: str = "information", timeout: float | None = None) -> None:
        """Show ``text`` after the state for ``timeout`` seconds (a newer notice replaces it)."""
        self.notice = " ".join(text.split())
        self._notice_style = {"warning": "status--notice-warning", "error": "status--notice-error"}.get(severity, "status--notice")
        if self._notice_timer is not None:
            self._notice_timer.stop()
        self._notice_timer = self.set_timer(timeout or NOTICE_S, self._clear_notice)
        self.show(*self._last)

    def _clear_notice(self) -> None:
        self.notice, self._notice_timer = "", None
        self.show(*self._last)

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
        if text.cell_len > width:
            text.truncate(width, overflow="ellipsis")  # only a long notice gets here: cut it, not the state
        self.shown = text.plain
        self.update(text, layout=False)  # one line, always: no layout pass per event

    def on_resize(self) -> None:
        if self._last[0] or self._last[1] or self._last[2] or self.notice:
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
        if self.notice:
            text.append(self.notice, self.get_component_rich_style(self._notice_style))
            text.append("  ")
        for i, (name, value) in enumerate(fields):
            if i:
                text.append(" | ", label)
            if name:
                text.append(f"{name} ", label)
            text.append(str(value))
        return text
