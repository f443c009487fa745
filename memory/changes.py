"""One write transaction on the bank's records: upserts, deletes and the events that explain them.

`ExperienceBank` opens a `Change` inside a DuckDB transaction; the rules of `bookkeeping` write
through it. Every change of a record is an `experience_events` row, and the in-process retrieval
index learns of the changes only after the transaction committed (`apply_to`).
"""

from __future__ import annotations

from typing import Any, Sequence

import duckdb
import pyarrow as pa

from .embedding import EMBEDDING_DIM, embed_many
from .index import RetrievalIndex
from .records import Experience, MemoryChange
from .retrieval import query_text
from .storage import EXP_COLUMNS, dumps, now, row_to_experience

_EVENT_SCHEMA = pa.schema(
    [
        ("event_id", pa.int64()), ("experience_id", pa.string()), ("op", pa.string()),
        ("delta", pa.float64()), ("score_after", pa.float64()), ("reason", pa.string()),
        ("trial_id", pa.string()), ("step", pa.int32()), ("tick", pa.int32()),
        ("before", pa.string()), ("after", pa.string()), ("undoes", pa.int64()),
        ("created_at", pa.timestamp("us")),
    ]
)

_UPSERT = (
    "ON CONFLICT (id) DO UPDATE SET kind = excluded.kind, task = excluded.task, "
    "condition = excluded.condition, payload = excluded.payload, text = excluded.text, "
    "goal_text = excluded.goal_text, trial_id = excluded.trial_id, step_first = excluded.step_first, "
    "step_last = excluded.step_last, score = excluded.score, reinforcements = excluded.reinforcements, "
    "merges = excluded.merges, uses = excluded.uses, successes = excluded.successes, "
    "failures = excluded.failures, created_tick = excluded.created_tick, "
    "last_useful_tick = excluded.last_useful_tick, updated_at = excluded.updated_at, "
    "embedding = excluded.embedding"
)


def fetch(con: duckdb.DuckDBPyConnection, ids: Sequence[str]) -> dict[str, Experience]:
    """The live experiences among `ids`, by id (absent ids are left out)."""
    if not ids:
        return {}
    rows = con.execute(
        f"SELECT {', '.join(EXP_COLUMNS)} FROM experiences WHERE id IN (SELECT unnest(?))", [list(ids)]
    ).fetchall()
    return {r[0]: row_to_experience(r) for r in rows}


def by_task_kind(con: duckdb.DuckDBPyConnection, task: str, kind: str) -> list[Experience]:
    """Every live experience of one task and kind, by id."""
    rows = con.execute(
        f"SELECT {', '.join(EXP_COLUMNS)} FROM experiences WHERE task = ? AND kind = ? ORDER BY id",
        [task, kind],
    ).fetchall()
    return [row_to_experience(r) for r in rows]


class Change:
    """Writes of one transaction at bank trial clock `tick`; event ids continue from `next_event`."""

    def __init__(self, con: duckdb.DuckDBPyConnection, tick: int, next_event: int) -> None:
        self.con = con
        self.tick = tick
        self.next_event = next_event
        self._index_ops: list[tuple[str, Any, Any]] = []

    def fetch(self, ids: Sequence[str]) -> dict[str, Experience]:
        return fetch(self.con, ids)

    def by_task_kind(self, task: str, kind: str) -> list[Experience]:
        return by_task_kind(self.con, task, kind)

    def write(self, records: Sequence[Experience], upsert: bool = True) -> None:
        """Upsert experiences (one Arrow batch); `upsert=False` for ids known to be new (faster)."""
        if not records:
            return
        emb = embed_many([query_text(r.goal_text, r.text) for r in records])
        stamp = now()
        cols: dict[str, Any] = {c: [getattr(r, c) for r in records] for c in EXP_COLUMNS}
        cols["condition"] = [dumps(r.condition) for r in records]
        cols["payload"] = [dumps(r.payload) for r in records]
        cols["created_at"] = [stamp] * len(records)
        cols["updated_at"] = [stamp] * len(records)
        batch = pa.table(cols)
        batch = batch.append_column(
            "embedding", pa.FixedSizeListArray.from_arrays(pa.array(emb.ravel(), pa.float32()), EMBEDDING_DIM)
        )
        self.con.register("_exp_batch", batch)
        try:
            # created_at is left out of the conflict update: an UPDATE is not a new record.
            self.con.execute(
                "INSERT INTO experiences BY NAME SELECT * REPLACE ("
                "condition::JSON AS condition, payload::JSON AS payload) FROM _exp_batch b "
                + (_UPSERT if upsert else "")
            )
        finally:
            self.con.unregister("_exp_batch")
        self._index_ops.append(("upsert", records, emb))

    def set_scores(self, ids: Sequence[str], scores: Sequence[float]) -> None:
        """Set the score of many records at once (one Arrow batch; forgetting's DECAY)."""
        batch = pa.table({"id": list(ids), "score": list(scores)})
        self.con.register("_decay_batch", batch)
        try:
            self.con.execute("UPDATE experiences SET score = d.score FROM _decay_batch d WHERE experiences.id = d.id")
        finally:
            self.con.unregister("_decay_batch")
        for exp_id, score in zip(ids, scores):
            self._index_ops.append(("score", exp_id, score))

    def delete(self, ids: Sequence[str]) -> None:
        if ids:
            self.con.execute("DELETE FROM experiences WHERE id IN (SELECT unnest(?))", [list(ids)])
            self._index_ops.append(("delete", list(ids), None))

    def log(self, events: list[dict[str, Any]]) -> list[MemoryChange]:
        """Append event rows (one Arrow batch) and return them as MemoryChanges.

        Each event is a dict with ``experience_id``, ``op``, ``delta``, ``reason`` and optionally
        ``score_after``, ``trial_id``, ``step``, ``before``/``after`` (record dicts), ``undoes``.
        """
        if not events:
            return []
        stamp = now()
        rows = []
        for ev in events:
            rows.append(
                {
                    "event_id": self.next_event,
                    "experience_id": ev["experience_id"],
                    "op": ev["op"],
                    "delta": float(ev["delta"]),
                    "score_after": ev.get("score_after"),
                    "reason": ev["reason"],
                    "trial_id": ev.get("trial_id"),
                    "step": ev.get("step"),
                    "tick": self.tick,
                    "before": None if ev.get("before") is None else dumps(ev["before"]),
                    "after": None if ev.get("after") is None else dumps(ev["after"]),
                    "undoes": ev.get("undoes"),
                    "created_at": stamp,
                }
            )
            self.next_event += 1
        batch = pa.Table.from_pylist(rows, schema=_EVENT_SCHEMA)
        self.con.register("_event_batch", batch)
        try:
            self.con.execute(
                "INSERT INTO experience_events BY NAME SELECT * REPLACE (before::JSON AS before, after::JSON AS after) "
                "FROM _event_batch"
            )
        finally:
            self.con.unregister("_event_batch")
        return [
            MemoryChange(r["op"], r["experience_id"], r["delta"], r["reason"], r["event_id"], r["score_after"])
            for r in rows
        ]

    def apply_to(self, index: RetrievalIndex | None) -> None:
        """Replay the committed writes on the in-process retrieval index (if it was built)."""
        ops, self._index_ops = self._index_ops, []
        if index is None:
            return
        for what, items, emb in ops:
            if what == "delete":
                for exp_id in items:
                    index.remove(exp_id)
            elif what == "score":
                index.set_score(items, emb)
            else:
                index.upsert_many(items, emb)
