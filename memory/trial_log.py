"""The trial log: trials, steps and retrievals rows, what SQL later asks of a run.

Step and retrieval rows are buffered and written in Arrow batches (a single-row INSERT costs
~1.7 ms, more than a retrieval itself); `flush` writes them. A kill -9 loses only rows not yet
flushed. `ExperienceBank` serialises calls and owns the connection.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping, Sequence

import duckdb
import pyarrow as pa

from .records import BankError, Retrieved
from .schema import first_row
from .storage import action_type, blocked, dumps, now, verdict_field

#: Buffered step rows are flushed once this many are waiting (and at trial end, maintain, close).
STEP_FLUSH_ROWS = 256


class TrialLog:
    """Rows of trials, their steps and the retrievals made for them.

    Args:
        connection: Returns the bank's (single-writer) connection; raises once it is closed.
    """

    def __init__(self, connection: Callable[[], duckdb.DuckDBPyConnection]) -> None:
        self._con = connection
        self._steps: list[dict[str, Any]] = []
        self._retrievals: list[dict[str, Any]] = []
        self.load_counter()

    def load_counter(self) -> None:
        """Continue retrieval ids after the highest stored one (at open and after a rollback)."""
        self._next_retrieval = first_row(
            self._con().execute("SELECT coalesce(max(retrieval_id), 0) + 1 FROM retrievals")
        )[0]

    def record_trial(self, trial_id: str, task: str, method: str, policy: str, seed: int, lab_id: str,
                     goal: Mapping[str, Any], started_lab_s: float, recording: str | None) -> None:
        try:
            self._con().execute(
                "INSERT INTO trials (trial_id, task, method, policy, seed, lab_id, goal, recording, "
                "started_lab_s, started_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [trial_id, task, method, policy, seed, lab_id, dumps(dict(goal)), recording, started_lab_s, now()],
            )
        except duckdb.ConstraintException as exc:
            raise BankError(f"trial {trial_id!r} is already recorded; trial ids must be unique") from exc

    def finish_trial(self, trial_id: str, success: bool, metrics: Mapping[str, Any], ended_lab_s: float | None) -> None:
        self.flush()
        updated = self._con().execute(
            "UPDATE trials SET success = ?, metrics = ?, ended_lab_s = ?, ended_at = ? WHERE trial_id = ? "
            "RETURNING trial_id",
            [bool(success), dumps(dict(metrics)), ended_lab_s, now(), trial_id],
        ).fetchall()
        if not updated:
            raise BankError(f"trial {trial_id!r} was never recorded; call record_trial at trial start")

    def mark_interrupted(self, trial_ids: Sequence[str], reason: str, ended_lab_s: float | None = None) -> int:
        """Mark rows of trials that never ended (Ctrl-C, a kill, a crash) as interrupted:
        ``metrics`` ``{"interrupted": true, "reason": ...}``; ``success`` stays NULL (the outcome
        is unknown: no success rate counts the trial either way). Rows that ended are left alone;
        returns how many were marked."""
        self.flush()
        marked = 0
        for trial_id in trial_ids:
            marked += len(self._con().execute(
                "UPDATE trials SET metrics = ?, ended_lab_s = ?, ended_at = ? WHERE trial_id = ? AND success IS NULL RETURNING trial_id",
                [dumps({"interrupted": True, "reason": reason}), ended_lab_s, now(), trial_id],
            ).fetchall())
        return marked

    def record_step(self, trial_id: str, step: int, action: Mapping[str, Any], verdict: Mapping[str, Any],
                    result: Mapping[str, Any], t_lab: float | None) -> None:
        self._steps.append(
            {
                "trial_id": trial_id,
                "step": int(step),
                "action_type": action_type(action),
                "action": dumps(dict(action)),
                "verdict": dumps(dict(verdict)),
                "result": dumps(dict(result)),
                "blocked": blocked(verdict),
                "gate_layer": verdict_field(verdict, "layer"),
                "gate_code": verdict_field(verdict, "code"),
                "t_lab": t_lab,
                "recorded_at": now(),
            }
        )
        if len(self._steps) >= STEP_FLUSH_ROWS:
            self.flush()

    def record_retrieval(self, task: str, goal_text: str, features: Mapping[str, Any], kinds: Sequence[str], k: int,
                         out: Sequence[Retrieved], trial_id: str | None, step: int | None, t0: float) -> None:
        """Buffer a retrievals row for a query started at `t0` (``time.perf_counter``)."""
        rid = self._next_retrieval
        self._next_retrieval += 1
        self._retrievals.append(
            {"retrieval_id": rid, "trial_id": trial_id, "step": step, "task": task, "goal_text": goal_text,
             "features": dumps(dict(features)), "kinds": list(kinds), "k": k,
             "experience_ids": [r.experience.id for r in out], "scores": [float(r.score) for r in out],
             "latency_ms": (time.perf_counter() - t0) * 1000.0, "created_at": now()}
        )
        if len(self._retrievals) >= STEP_FLUSH_ROWS:
            self.flush()

    def flush(self) -> None:
        """Write buffered steps and retrievals rows, one Arrow batch per table."""
        if self._steps:
            batch, self._steps = pa.Table.from_pylist(self._steps), []
            self._insert_batch("steps", batch, ("action", "verdict", "result"))
        if self._retrievals:
            batch, self._retrievals = pa.Table.from_pylist(self._retrievals), []
            self._insert_batch("retrievals", batch, ("features",))

    def _insert_batch(self, table: str, batch: pa.Table, json_columns: Sequence[str]) -> None:
        con = self._con()
        replace = ", ".join(f"{c}::JSON AS {c}" for c in json_columns)
        con.register("_batch", batch)
        try:
            con.execute(f"INSERT INTO {table} BY NAME SELECT * REPLACE ({replace}) FROM _batch")
        finally:
            con.unregister("_batch")
