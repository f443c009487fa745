"""Time series of the lab's instruments (pH, EC, balance mass over lab time), fed by events.

The trial's thread appends to it and the UI thread reads snapshots, so a flood of ``sensor``
events never has to reach the UI one by one: the UI is told "there is news" (a message that
``can_replace`` its predecessor) and draws the latest snapshot.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

#: Points kept per quantity; older ones are thinned out (every second one dropped).
MAX_POINTS = 2000

QUANTITIES = ("ph", "ec_us_cm", "balance_g")


@dataclass
class SeriesSnapshot:
    """An immutable copy for the UI: ``points[q]`` is a list of (t_lab s, value)."""

    points: dict[str, list[tuple[float, float]]] = field(default_factory=lambda: {q: [] for q in QUANTITIES})

    def latest(self, quantity: str) -> float | None:
        pts = self.points.get(quantity) or []
        return pts[-1][1] if pts else None


class SensorSeries:
    """Thread-safe accumulation of instrument readings from ``sensor`` and ``dispatch`` events."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._points: dict[str, list[tuple[float, float]]] = {q: [] for q in QUANTITIES}

    def observe(self, event: dict[str, Any]) -> bool:
        """Take the readings an event carries; True when something was added.

        ``sensor`` events carry all three instruments; a ``dispatch`` of ``measure`` carries the
        settled pH/EC reading, which is the one a chemist would plot.
        """
        t, data = event.get("type"), event.get("data") or {}
        if t == "sensor":
            values = {q: data.get(q) for q in QUANTITIES}
        elif t == "dispatch" and data.get("ok") and (data.get("action") or {}).get("action") == "measure":
            fb = data.get("feedback") or {}
            values = {"ph": fb.get("ph"), "ec_us_cm": fb.get("ec_us_cm")}
        else:
            return False
        t_lab = float(event.get("t_lab", 0.0))
        added = False
        with self._lock:
            for q, v in values.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    pts = self._points[q]
                    if pts and pts[-1][0] == t_lab and pts[-1][1] == v:
                        continue
                    pts.append((t_lab, float(v)))
                    if len(pts) > MAX_POINTS:
                        del pts[1::2]
                    added = True
        return added

    def snapshot(self) -> SeriesSnapshot:
        with self._lock:
            return SeriesSnapshot({q: list(p) for q, p in self._points.items()})
