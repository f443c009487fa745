"""App-wide messages. The trial runs in a worker thread (or the lab process) and reaches the UI
only through these: :func:`message_for` turns each record of ``runtime/protocol.py`` into one.

High-rate updates (sensor series, camera frames) are dataclass-like messages whose
``can_replace`` lets a newer one replace an older one still in the queue (as in Toolong), so a
flood collapses to the latest and the UI never falls behind the lab. They are posted to the
screen that handles them and do not bubble on to the app.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from textual.message import Message

from labconsole.runtime import protocol
from labconsole.runtime.protocol import Prediction
from labconsole.runtime.series import SeriesSnapshot
from labconsole.runtime.thumbnail import thumbnail_pixels


class LabEvent(Message, bubble=False):
    """One event of the trial's event stream (not ``sensor`` or ``camera``: those have their own)."""


    def __init__(self, event: dict[str, Any]) -> None:
        super().__init__()
        self.event = event

    def can_replace(self, message: Message) -> bool:
        # Sensor readings collapse to the latest; every other event must arrive.
        return isinstance(message, LabEvent) and self.event["type"] == "sensor" and message.event["type"] == "sensor"


class SensorsUpdated(Message, bubble=False):
    """New instrument readings; ``snapshot`` holds the whole series so far."""


    def __init__(self, snapshot: SeriesSnapshot, t_lab: float) -> None:
        super().__init__()
        self.snapshot, self.t_lab = snapshot, t_lab

    def can_replace(self, message: Message) -> bool:
        return isinstance(message, SensorsUpdated)


class CameraFrame(Message, bubble=False):
    """A decoded thumbnail of the latest camera frame."""


    def __init__(self, rgb: np.ndarray | None, t_lab: float, seq: int) -> None:
        super().__init__()
        self.rgb, self.t_lab, self.seq = rgb, t_lab, seq

    def can_replace(self, message: Message) -> bool:
        return isinstance(message, CameraFrame)


class ApprovalRequested(Message, bubble=False):
    """The trial waits for a person to approve, veto or edit ``action``.

    ``context`` has ``step``, ``intent``, ``verdict`` and ``routed_by`` (the mode or rule that
    sent it to a person).
    """


    def __init__(self, action: dict[str, Any], context: dict[str, Any]) -> None:
        super().__init__()
        self.action = action
        self.context = context


class ApprovalResolved(Message, bubble=False):
    """The person decided (posted by the console when it hands the decision to the trial)."""


    def __init__(self, kind: str, action: dict[str, Any], reason: str = "") -> None:
        super().__init__()
        self.kind, self.action, self.reason = kind, action, reason


class AssistanceRequested(Message, bubble=False):
    """The trial waits for the person at the console to do a job at the bench (done / cannot).

    ``request`` has ``request``, ``target`` and ``reason`` (the agent's text); ``context`` ``step``.
    """

    def __init__(self, request: dict[str, Any], context: dict[str, Any]) -> None:
        super().__init__()
        self.request, self.context = request, context


class AssistanceAnswered(Message, bubble=False):
    """The person answered a request for help (posted by the console as it hands the answer over)."""

    def __init__(self, done: bool, note: str = "") -> None:
        super().__init__()
        self.done, self.note = done, note


class PreviewReady(Message, bubble=False):
    """The predicted effect of the pending action with hash ``action_hash``."""


    def __init__(self, action_hash: str, prediction: Prediction) -> None:
        super().__init__()
        self.action_hash, self.prediction = action_hash, prediction


class TrialStarted(Message, bubble=False):
    """A trial worker started (``spec`` is its :class:`labconsole.session.RunSpec`)."""


    def __init__(self, spec: Any) -> None:
        super().__init__()
        self.spec = spec


class TrialFinished(Message, bubble=False):
    """The trial ended: its result dict, or the error that stopped it."""


    def __init__(self, result: dict[str, Any] | None, error: str | None = None) -> None:
        super().__init__()
        self.result = result
        self.error = error


# ---------------------------------------------------------------------------------------- records

def message_for(record: Any) -> Message:
    """The Textual message of a trial's record: any of ``protocol.TO_CONSOLE`` but the lab
    process's own ``TrialClosed`` and ``BankReply``.

    Raises:
        TypeError: ``record`` is not something a trial shows.
    """
    if isinstance(record, protocol.TrialEvent):
        return LabEvent(record.event)
    if isinstance(record, protocol.SeriesUpdate):
        return SensorsUpdated(SeriesSnapshot(record.points), record.t_lab)
    if isinstance(record, protocol.CameraThumbnail):
        return CameraFrame(thumbnail_pixels(record), record.t_lab, record.seq)
    if isinstance(record, protocol.ApprovalRequest):
        return ApprovalRequested(record.action, record.context)
    if isinstance(record, protocol.AssistanceRequest):
        return AssistanceRequested(record.request, record.context)
    if isinstance(record, protocol.PreviewResult):
        return PreviewReady(record.action_hash, record.prediction)
    if isinstance(record, protocol.TrialEnded):
        return TrialFinished(record.result, record.error)
    raise TypeError(f"{type(record).__name__} is not a record a trial shows")
