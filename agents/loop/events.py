"""The one event stream: typed, JSON-serialisable events that every consumer reads.

The trial loop emits; the console, the recorder, the benchmark and the memory subscribe. No
component reaches into another to find out what happened (docs/contracts.md pins the shape).
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

EVENT_TYPES = (
    "trial.start",
    "retrieval",
    "state",
    "proposal",
    "gate",
    "decision",
    "dispatch",
    "grasp",
    "checkpoint",
    "sensor",
    "camera",
    "memory",
    "llm",
    "assistance",
    "trial.end",
    "log",
)


@dataclass(frozen=True, slots=True)
class Event:
    """One event of a trial. ``data`` must be JSON-serialisable (checked on emit)."""

    type: str
    trial_id: str
    seq: int
    step: int
    t_lab: float
    t_wall: float
    data: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.type,
            "trial_id": self.trial_id,
            "seq": self.seq,
            "step": self.step,
            "t_lab": self.t_lab,
            "t_wall": self.t_wall,
            "data": self.data,
        }


Subscriber = Callable[[dict[str, Any]], None]


def _finite(obj: Any) -> Any:
    """Replace non-finite floats with None: JSON has no NaN, and readers choke on it."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


class EventStream:
    """Numbers events of one trial and fans them out to subscribers, in order.

    Subscribers are called synchronously in the emitting thread: the recorder must have written
    an event before the next action is dispatched, or a crash could lose it.
    """

    def __init__(self, trial_id: str, clock: Callable[[], float]):
        self.trial_id = trial_id
        self._clock = clock
        self._seq = 0
        self._subscribers: list[Subscriber] = []
        self._lock = threading.Lock()
        self.step = 0

    def subscribe(self, fn: Subscriber) -> None:
        self._subscribers.append(fn)

    def emit(self, type_: str, data: dict[str, Any] | None = None, *, step: int | None = None, t_lab: float | None = None) -> dict[str, Any]:
        """Number, stamp and fan out one event; ``t_lab`` (s) for a reading taken earlier than now."""
        if type_ not in EVENT_TYPES:
            raise ValueError(f"unknown event type {type_!r}; valid: {', '.join(EVENT_TYPES)}")
        payload = _finite(data or {})
        json.dumps(payload)  # fail here, at the source, not in a consumer
        with self._lock:
            event = Event(
                type=type_,
                trial_id=self.trial_id,
                seq=self._seq,
                step=self.step if step is None else step,
                t_lab=round(float(self._clock() if t_lab is None else t_lab), 6),
                t_wall=time.time(),
                data=payload,
            ).to_dict()
            self._seq += 1
            for fn in self._subscribers:
                fn(event)
        return event
