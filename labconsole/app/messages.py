"""App-wide messages. The trial runs in a worker thread and reaches the UI only through these."""

from __future__ import annotations

from typing import Any

from textual.message import Message


class LabEvent(Message):
    """One event of the trial's event stream."""

    def __init__(self, event: dict[str, Any]) -> None:
        super().__init__()
        self.event = event

    def can_replace(self, message: Message) -> bool:
        # A flood of sensor readings collapses to the latest one.
        return isinstance(message, LabEvent) and self.event["type"] == "sensor" and message.event["type"] == "sensor"


class ApprovalRequested(Message):
    """The trial waits for a person to approve, veto or edit ``action``."""

    def __init__(self, action: dict[str, Any], context: dict[str, Any]) -> None:
        super().__init__()
        self.action = action
        self.context = context


class TrialFinished(Message):
    def __init__(self, result: dict[str, Any] | None, error: str | None = None) -> None:
        super().__init__()
        self.result = result
        self.error = error
