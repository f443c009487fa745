"""The executor's progress: every committed row of every unit, from any node, on one bar."""

from __future__ import annotations

from typing import Any

from labconsole.progress import ProgressBar


class ClusterProgress:
    """Counts rows across units on a :class:`~labconsole.progress.ProgressBar`; shows units done,
    failed, retried, and the last row's unit."""

    def __init__(self, total_rows: int, units: int, label: str = "rows") -> None:
        self.units, self.done, self.failed, self.retried = units, 0, 0, 0
        self._bar = ProgressBar(total_rows, label)
        self._last = ""

    def _info(self) -> str:
        parts = [f"units {self.done}/{self.units}"]
        if self.failed:
            parts.append(f"failed {self.failed}")
        if self.retried:
            parts.append(f"retried {self.retried}")
        if self._last:
            parts.append(f"last: {self._last}")
        return "  ".join(parts)

    def row(self, event: Any) -> None:
        if event.attempt > 1:
            self.retried = max(self.retried, 1)
        self._last = f"{event.key} #{event.index}"
        self._bar.advance(self._info())

    def unit_done(self, result: Any) -> None:
        self.done += 1
        self.failed += int(not result.ok)
        self.retried += int(result.attempts > 1)
        self._bar.note(self._info())

    def close(self) -> None:
        self._bar.close()
