"""The one executor for long runs: in-process (``local``) or on Ray (``ray``, an address).

    with open_executor("ray") as ex:
        results = ex.run([StreamUnit("labevolver-s1", cfg1), StreamUnit("inner-s1", cfg2)],
                         on_row=print, progress=True)

``run`` returns one :class:`UnitResult` per unit, in the order given, after every unit has
finished or failed; ``on_row`` sees each row as it commits (from any node), once. A unit that
raises is reported failed with its error (on Ray after its retries); the others still finish.
"""

from __future__ import annotations

import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from labconsole.cluster.units import Row, Unit

class ClusterError(RuntimeError):
    """The cluster could not be reached or used (the message says what to do)."""


@dataclass(frozen=True)
class RowEvent:
    """One committed row, as it arrives: from which unit, which attempt, which worker."""

    key: str
    index: int
    row: Row
    attempt: int = 1
    pid: int | None = None
    node: str | None = None


@dataclass
class UnitResult:
    """How a unit ended: its rows (by index, each once), or its error."""

    key: str
    status: str  # "ok" | "failed"
    rows: list[Row] = field(default_factory=list)
    error: str | None = None
    attempts: int = 1
    wall_s: float = 0.0
    workdir: str | None = None
    #: CPU seconds of the process that ran the unit's last attempt, while it ran.
    cpu_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict[str, Any]:
        return {"key": self.key, "status": self.status, "rows": len(self.rows), "error": self.error,
                "attempts": self.attempts, "wall_s": round(self.wall_s, 3), "cpu_s": round(self.cpu_s, 3)}


class Executor:
    """Runs units; ``local`` one after another here, ``ray`` as Ray tasks (see ray_executor)."""

    name = "local"

    def __init__(self, workdir: str | Path | None = None) -> None:
        self._tmp = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="labconsole-cluster-")
            workdir = self._tmp.name
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)

    def unit_dir(self, unit: Unit) -> Path:
        return self.workdir / unit.key

    def run(self, units: Sequence[Unit], *, on_row: Callable[[RowEvent], None] | None = None,
            progress: bool | Any = False) -> list[UnitResult]:
        _check_keys(units)
        bar = _progress(progress, units)
        results = []
        try:
            for unit in units:
                t0, c0, rows, seen = time.perf_counter(), time.process_time(), [], set()
                try:
                    for index, row in unit.run(self.unit_dir(unit)):
                        if index in seen:
                            continue
                        seen.add(index)
                        rows.append(row)
                        event = RowEvent(unit.key, index, row)
                        if bar is not None:
                            bar.row(event)
                        if on_row is not None:
                            on_row(event)
                    results.append(UnitResult(unit.key, "ok", rows, wall_s=time.perf_counter() - t0, workdir=str(self.unit_dir(unit)),
                                              cpu_s=time.process_time() - c0))
                except Exception as exc:  # a failing unit is reported; the others run
                    error = f"{type(exc).__name__}: {exc}"
                    results.append(UnitResult(unit.key, "failed", rows, error, wall_s=time.perf_counter() - t0,
                                              workdir=str(self.unit_dir(unit))))
                    results[-1].traceback = traceback.format_exc()  # type: ignore[attr-defined]
                if bar is not None:
                    bar.unit_done(results[-1])
        finally:
            if bar is not None:
                bar.close()
        return results

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> dict[str, Any]:
        return {"executor": self.name, "workers": 1}


LocalExecutor = Executor


def _check_keys(units: Iterable[Unit]) -> None:
    keys = [u.key for u in units]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"unit keys must be unique within a run; repeated: {', '.join(dup)}")


def _progress(progress: bool | Any, units: Sequence[Unit]) -> Any:
    if progress is False or progress is None:
        return None
    if progress is True:
        from labconsole.cluster.progress import ClusterProgress

        return ClusterProgress(sum(u.total for u in units), len(units))
    return progress
