"""Event log: dispatches, checkpoints, memory changes and the trial's start and end."""

from __future__ import annotations

from typing import Any

from rich.text import Text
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

    def entry(self, e: LogEntry) -> None:
        body_style = self.get_component_rich_style(f"event-log--{e.level}") if e.level != "info" else ""
        self.write(Text.assemble((f"[{e.t_lab:8.1f} s] ", self.get_component_rich_style("event-log--time")), (e.type, self.get_component_rich_style("event-log--type")), (" " + e.text, body_style)))

    def note(self, text: str, level: str = "info", t_lab: float = 0.0) -> None:
        """A line from the console itself (not an event)."""
        self.entry(LogEntry(t_lab, "console", text, level))

    def replace_all(self, entries: list[LogEntry]) -> None:
        self.clear()
        for e in entries:
            self.entry(e)
