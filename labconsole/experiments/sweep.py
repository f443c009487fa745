"""Continual streams through the executor, back as ``EvolutionRun``s (what the commands print).

``run_streams`` is what ``bench evolve``, ``bench memory_growth`` and ``evolve --seeds`` call
with ``--cluster``: one :class:`StreamUnit` per config, rows as they commit, one progress bar,
optionally the sweep file (``gather``) and each stream's final bank copied where asked.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from labconsole.cluster.executor import UnitResult
from labconsole.cluster.flags import open_executor
from labconsole.experiments.continual import EvolutionRun, TrialRow, window_means
from labconsole.experiments.streams import StreamUnit, final_bank


@dataclass
class SweepRun:
    runs: dict[str, Any]  # key -> EvolutionRun (streams that finished)
    results: list[UnitResult]
    cluster: dict[str, Any]
    wall_s: float
    sweep_db: str | None = None

    @property
    def failed(self) -> dict[str, str]:
        return {r.key: r.error or "failed" for r in self.results if not r.ok}

    def report(self) -> dict[str, Any]:
        """What the commands add to their JSON: where it ran, how long, what failed."""
        out: dict[str, Any] = {"cluster": self.cluster, "wall_s": round(self.wall_s, 2),
                               "streams": [r.to_dict() for r in self.results]}
        if self.failed:
            out["failed"] = self.failed
        if self.sweep_db:
            out["sweep_db"] = self.sweep_db
        return out


def lab_name(cfg: Any) -> str:
    if cfg.lab == "chemistry":
        return "chemistry bench (no MuJoCo)"
    return "mujoco (sim.Lab)"


def run_streams(configs: dict[str, Any], *, cluster: str = "local", workdir: str | Path | None = None, progress: bool = True,
                sweep_db: str | None = None, tags: dict[str, dict[str, Any]] | None = None,
                banks: dict[str, str] | None = None, retries: int = 2) -> SweepRun:
    """Run each config as a stream on ``cluster``; returns the finished runs and every result."""
    row_fields = {f.name for f in fields(TrialRow)}
    units = [StreamUnit(key, cfg, tags=(tags or {}).get(key, {})) for key, cfg in configs.items()]
    t0 = time.perf_counter()
    with open_executor(cluster, workdir=workdir, retries=retries) as ex:
        info = ex.describe()
        results = ex.run(units, progress=progress)
        wall = time.perf_counter() - t0
        if sweep_db:
            from labconsole.experiments.sweep_file import gather

            gather(sweep_db, units, results)
        for key, dest in (banks or {}).items():
            _export_bank(next(r for r in results if r.key == key), dest)
    runs = {}
    for r in results:
        if r.ok:
            cfg = configs[r.key]
            runs[r.key] = EvolutionRun(cfg, lab_name(cfg), [TrialRow(**{k: v for k, v in row.items() if k in row_fields}) for row in r.rows], r.wall_s)
    return SweepRun(runs, results, info, wall, sweep_db)


def _export_bank(result: UnitResult, dest: str) -> None:
    bank = final_bank(Path(result.workdir)) if result.workdir else None
    if bank is None or not bank.exists():
        return
    Path(dest).parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(bank, dest)
    wal = Path(str(bank) + ".wal")
    if wal.exists():  # a stream that did not finish: its last copy still has its log
        shutil.copyfile(wal, dest + ".wal")


class SeedRuns:
    """One method's streams over several seeds, summarised as one run: means over the seeds."""

    def __init__(self, runs: list[Any]) -> None:
        self.runs = runs
        self.lab_name = runs[0].lab_name
        self.rows = [row for r in runs for row in r.rows]
        self.wall_s = sum(r.wall_s for r in runs)

    def summary(self, window: int = 20) -> dict[str, Any]:
        w = max(1, min(window, min(len(r.rows) for r in self.runs)))
        return {"window": w, "seeds": [r.config.seed for r in self.runs],
                "first": window_means([x for r in self.runs for x in r.rows[:w]]),
                "last": window_means([x for r in self.runs for x in r.rows[-w:]]),
                "all": window_means(self.rows), "memory_size": round(sum(r.rows[-1].memory_size for r in self.runs) / len(self.runs), 1),
                "extracted_total": sum(x.extracted for x in self.rows),
                "wall_s_per_trial": round(self.wall_s / max(len(self.rows), 1), 3)}


def by_method(sweep: SweepRun, methods: list[str]) -> dict[str, Any]:
    """The sweep's finished runs per method: one run, or a SeedRuns over its seeds."""
    out: dict[str, Any] = {}
    for m in methods:
        mine = [r for r in sweep.runs.values() if r.config.method == m]
        if mine:
            out[m] = mine[0] if len(mine) == 1 else SeedRuns(sorted(mine, key=lambda r: r.config.seed))
    return out
