"""Run the lab at a chosen speed: lab time advances at ``speed`` x wall time.

The simulated lab is much faster than real time, so a headless trial finishes in seconds. A
person watching wants to see it happen; the pacer sleeps in the trial's thread, on each event,
until wall time has caught up with lab time / speed. ``speed=None`` means "max" (no sleeping).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

#: The speeds the console offers (None = as fast as the CPU allows).
SPEEDS: tuple[float | None, ...] = (1.0, 2.0, 5.0, 10.0, 30.0, 100.0, 300.0, 1000.0, None)


def speed_label(speed: float | None) -> str:
    """``"max"``, ``"1x"``, ``"100x"``..."""
    return "max" if speed is None else f"{speed:g}x"


def parse_speed(text: str | float | None) -> float | None:
    """``"max"``, ``"100"``, ``"100x"`` or a number -> speed (None = max).

    Raises:
        ValueError: not a positive number or "max".
    """
    if text is None:
        return None
    if isinstance(text, (int, float)):
        value = float(text)
    else:
        t = text.strip().lower()
        if t in ("", "max", "inf"):
            return None
        t = t.removesuffix("x")
        try:
            value = float(t)
        except ValueError:
            raise ValueError(f"speed {text!r} is not a number; use e.g. 1, 10x, 100x or max") from None
    if not value > 0:
        raise ValueError(f"speed must be positive (got {value:g}); use max for no limit")
    return value


class LabPacer:
    """Sleep so that lab time advances at ``speed`` x wall time.

    The anchor (a lab time and the wall time it was reached) moves forward whenever the trial
    falls behind by more than ``slack_s``: after a person took a minute to approve an action,
    the trial must not rush through the next minute of lab time to "catch up".

    Args:
        speed: Lab seconds per wall second; None for no limit. May be changed at any time.
        interrupt: An event that cuts a sleep short (the console's "stop now").
        slack_s: How far behind schedule (wall s) the pacer tolerates before re-anchoring.
    """

    def __init__(self, speed: float | None = None, interrupt: threading.Event | None = None, slack_s: float = 0.25,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._speed = speed
        self.interrupt = interrupt or threading.Event()
        self.slack_s = slack_s
        self._clock = clock
        self._anchor: tuple[float, float] | None = None  # (t_lab, wall)
        self.slept_s = 0.0

    @property
    def speed(self) -> float | None:
        return self._speed

    @speed.setter
    def speed(self, value: float | None) -> None:
        # A new speed starts a new schedule from here.
        self._speed = value
        self._anchor = None

    def reanchor(self) -> None:
        """Forget the schedule (call after the trial waited for a person)."""
        self._anchor = None

    def wait_for(self, t_lab: float) -> float:
        """Block until lab time ``t_lab`` (s) is due at the current speed; returns seconds slept."""
        speed = self._speed
        now = self._clock()
        if speed is None:
            return 0.0
        if self._anchor is None or t_lab < self._anchor[0]:
            self._anchor = (t_lab, now)
            return 0.0
        due = self._anchor[1] + (t_lab - self._anchor[0]) / speed
        delay = due - now
        if delay <= 0:
            if -delay > self.slack_s:
                self._anchor = (t_lab, now)
            return 0.0
        self.interrupt.wait(delay)
        slept = self._clock() - now
        self.slept_s += slept
        return slept
