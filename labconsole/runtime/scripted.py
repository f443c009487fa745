"""The scripted trial backend: a fixed list of events instead of a lab (snapshot tests, demos).

The events go through the same ``_on_event`` as a live trial's (series, camera thumbnails,
pause signals), without pacing and without a lab, so what the console draws is exactly what a
live trial with these events would make it draw.
"""

from __future__ import annotations

from typing import Any

from labconsole.runtime.live import LiveTrial


class ScriptedTrial(LiveTrial):
    """A :class:`LiveTrial` fed from ``events``; ``pending`` ends the feed with that
    ``(action, context)`` waiting for approval. It has no lab, so it cannot preview."""

    def __init__(self, events: list[dict[str, Any]], *args: Any, pending: tuple[dict[str, Any], dict[str, Any]] | None = None, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.events, self.pending_request = events, pending
        self.pacer.speed = None

    def run(self) -> None:
        for e in self.events:
            self._on_event(e)
        if self.pending_request is not None:
            action, context = self.pending_request
            self.approver.pending = action
            self._on_request(action, context)
