"""One progress bar on stderr for a whole run: every committed row of every unit, from any node."""

from __future__ import annotations

from typing import Any


class ClusterProgress:
    """Counts rows across units; shows units done, failed, retried, and the last row's unit."""

    def __init__(self, total_rows: int, units: int, label: str = "rows") -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self.units, self.done, self.failed, self.retried = units, 0, 0, 0
        self._progress = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                                  TextColumn("{task.fields[info]}"), console=Console(stderr=True), transient=False)
        self._progress.__enter__()
        self._task = self._progress.add_task(label, total=total_rows, info="")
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
        self._progress.update(self._task, advance=1, info=self._info())

    def unit_done(self, result: Any) -> None:
        self.done += 1
        self.failed += int(not result.ok)
        self.retried += int(result.attempts > 1)
        self._progress.update(self._task, info=self._info())

    def close(self) -> None:
        self._progress.__exit__(None, None, None)
