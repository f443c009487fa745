"""App-wide messages. The trial runs in a worker thread and reaches the UI only through these.

High-rate updates (sensor series, camera frames) are dataclass-like messages whose
``can_replace`` lets a newer one replace an older one still in the queue (as in Toolong), so a
flood collapses to the latest and the UI never falls behind the lab. They are posted to the
screen that handles them and do not bubble on to the app.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from textual.message import Message

from labconsole.runtime.preview import Prediction
from labconsole.runtime.series import SeriesSnapshot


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


# ---------------------------------------------------------------------------------------- wire

def to_wire(message: Message) -> tuple[str, tuple[Any, ...]]:
    """A trial's message as plain picklable data (the lab process sends these to the console)."""
    if isinstance(message, LabEvent):
        return "LabEvent", (message.event,)
    if isinstance(message, SensorsUpdated):
        return "SensorsUpdated", (message.snapshot.points, message.t_lab)
    if isinstance(message, CameraFrame):
        return "CameraFrame", (message.rgb, message.t_lab, message.seq)
    if isinstance(message, ApprovalRequested):
        return "ApprovalRequested", (message.action, message.context)
    if isinstance(message, PreviewReady):
        return "PreviewReady", (message.action_hash, message.prediction)
    if isinstance(message, TrialFinished):
        return "TrialFinished", (message.result, message.error)
    raise TypeError(f"{type(message).__name__} does not travel between processes")


def from_wire(kind: str, args: tuple[Any, ...]) -> Message:
    """The message :func:`to_wire` encoded."""
    if kind == "SensorsUpdated":
        points, t_lab = args
        return SensorsUpdated(SeriesSnapshot(points), t_lab)
    cls = {"LabEvent": LabEvent, "CameraFrame": CameraFrame, "ApprovalRequested": ApprovalRequested, "PreviewReady": PreviewReady, "TrialFinished": TrialFinished}[kind]
    return cls(*args)
