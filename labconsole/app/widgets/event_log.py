"""Event log: dispatches, checkpoints, memory changes and the trial's start and end."""

from __future__ import annotations

from collections import deque
from typing import Any

from rich.text import Text
from textual.events import Resize
from textual.widgets import RichLog

from labconsole.app.model import LogEntry


class EventLog(RichLog):
    """One line per logged event, stamped with lab time."""

    COMPONENT_CLASSES = {"event-log--time", "event-log--type", "event-log--error", "event-log--warning", "event-log--success"}
    DEFAULT_CSS = """
    EventLog > .event-log--time { color: $text-muted; }
    EventLog > .event-log--type { text-style: bold; }
    EventLog > .event-log--error { color: $error; }
    EventLog > .event-log--warning { color: $warning; }
    EventLog > .event-log--success { color: $success; text-style: bold; }
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__(wrap=True, markup=False, min_width=30, max_lines=2000, **kw)
        self.border_title = "Events"
        # Kept so a change of width re-wraps every line to the new width (lines written before
        # the first layout were wrapped at min_width).
        self._entries: deque[LogEntry] = deque(maxlen=2000)
        self._wrapped_at = 0

    def entry(self, e: LogEntry) -> None:
        self._entries.append(e)
        self._write(e)

    def on_resize(self, event: Resize) -> None:
        width = self.scrollable_content_region.width
        if width and width != self._wrapped_at:
            self._wrapped_at = width
            entries = list(self._entries)
            self.clear()
            for e in entries:
                self._write(e)

    def _write(self, e: LogEntry) -> None:
        body_style = self.get_component_rich_style(f"event-log--{e.level}") if e.level != "info" else ""
        self.write(Text.assemble((f"[{e.t_lab:8.1f} s] ", self.get_component_rich_style("event-log--time")), (e.type, self.get_component_rich_style("event-log--type")), (" " + e.text, body_style)))

    def note(self, text: str, level: str = "info", t_lab: float = 0.0) -> None:
        """A line from the console itself (not an event); a traceback is cut to what a person can act on."""
        self.entry(LogEntry(t_lab, "console", readable_error(text), level))

    def replace_all(self, entries: list[LogEntry]) -> None:
        self.clear()
        self._entries.clear()
        for e in entries:
            self.entry(e)


def readable_error(text: str) -> str:
    """A trial's error as a person reads it: the message, not the Python traceback after it.

    Bank errors get the CLI's advice (who holds a locked bank, what a damaged one needs).
    """
    if "Traceback (most recent call last)" not in text:
        return text
    head = text.split("Traceback (most recent call last)", 1)[0].rstrip()
    if "BankError" in head or "duckdb" in head.lower():
        from labconsole.bank_advice import explain_bank_error

        intro, _, message = head.rpartition("\n")
        detail = message.split(": ", 1)[1] if ": " in message else message
        head = (intro + "\n" if intro else "") + explain_bank_error(detail)
    return head
