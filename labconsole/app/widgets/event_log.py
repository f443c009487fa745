"""Event log: dispatches, checkpoints, memory changes and the trial's start and end."""

from __future__ import annotations

from typing import Any

from rich.text import Text

from labconsole.app.model import LogEntry
from labconsole.app.widgets.reflow_log import ReflowLog


class EventLog(ReflowLog[LogEntry]):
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
        super().__init__(min_width=30, **kw)
        self.border_title = "Events"

    def render_entry(self, e: LogEntry) -> Text:
        body_style = self.get_component_rich_style(f"event-log--{e.level}") if e.level != "info" else ""
        return Text.assemble((f"[{e.t_lab:8.1f} s] ", self.get_component_rich_style("event-log--time")), (e.type, self.get_component_rich_style("event-log--type")), (" " + e.text, body_style))

    def note(self, text: str, level: str = "info", t_lab: float = 0.0) -> None:
        """A line from the console itself (not an event); a traceback is cut to what a person can act on."""
        self.entry(LogEntry(t_lab, "console", readable_error(text), level))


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
