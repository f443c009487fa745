"""The experience bank: one DuckDB file, one writer, every change an event.

`ExperienceBank` owns the write connection. Analysis of a live bank goes through this object
(`sql`) or through a read-only copy (`snapshot`), because DuckDB allows a single writer per file.
"""

from __future__ import annotations

import functools
import os
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import duckdb
import numpy as np
import pyarrow as pa

from . import forgetting, maintenance
from .embedding import EMBEDDING_DIM, embed, embed_many
from .index import RetrievalIndex
from .records import KINDS, BankError, Experience, MemoryChange, Retrieved, UnknownExperience
from .retrieval import WEIGHTS, ranking_sql, query_text
from .schema import ensure_schema, first_row, schema_version
from .storage import (
    EXP_COLUMNS,
    action_type,
    blocked,
    dumps,
    loads,
    now,
    open_connection,
    row_to_experience,
    sql_str,
    verdict_field,
)

#: Buffered step rows are flushed once this many are waiting (and at trial end, maintain, close).
STEP_FLUSH_ROWS = 256

def _serialised(method: Any) -> Any:
    """Run a public method under the bank's lock.

    The console calls the bank from a trial worker thread and from the UI (``sql``, ``stats``);
    a DuckDB connection must not be used by two threads at once.
    """

    @functools.wraps(method)
    def locked(self: "ExperienceBank", *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return method(self, *args, **kwargs)

    return locked


class ExperienceBank:
    """Experience bank on DuckDB: trials, steps, experiences, their events and retrievals.

    Args:
        path: DuckDB file (created with its schema if missing), or ":memory:" for tests.
        read_only: open without writing; the file must exist. Retrievals are not logged.
        max_records: bound on live experiences, enforced at the end of each `maintain`
            (None: unbounded, for benchmarks and imports).
        forgetting: decay records not useful in a trial (default). Off only to measure what
            forgetting buys (`labconsole bench memory_growth`); downvoted records below zero
            are still deleted.
    """

    def __init__(
        self,
        path: str | os.PathLike[str] = ":memory:",
        *,
        read_only: bool = False,
        max_records: int | None = maintenance.DEFAULT_MAX_RECORDS,
        forgetting: bool = True,
    ) -> None:
        self.path = str(path)
        self.read_only = read_only
        self.max_records = max_records
        self.forgetting = forgetting
        self._lock = threading.RLock()
        self._con = open_connection(self.path, read_only)
        if read_only:
            version = schema_version(self._con)
            if version is None:
                self._con.close()
                raise BankError(f"{self.path} is a DuckDB file but not an experience bank (no bank_meta table)")
        else:
            ensure_schema(self._con)
        self._steps: list[dict[str, Any]] = []
        self._retrievals: list[dict[str, Any]] = []
        # Built on first retrieval: `labconsole sql` and maintenance never need it.
        self._index: RetrievalIndex | None = None
        self._load_counters()

    # ----------------------------------------------------------------- plumbing

    @_serialised
    def close(self) -> None:
        """Flush buffered steps and close the connection (idempotent)."""
        if self._con is None:
            return
        if not self.read_only:
            self.flush()
        self._con.close()
        self._con = None  # type: ignore[assignment]

    def __enter__(self) -> "ExperienceBank":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def connection(self) -> duckdb.DuckDBPyConnection:
        """The bank's own DuckDB connection (the single writer); for queries, prefer `sql`."""
        if self._con is None:
            raise BankError("the experience bank is closed; open a new ExperienceBank")
        return self._con

    def _writable(self) -> None:
        if self.read_only:
            raise BankError(f"{self.path} was opened read_only; open ExperienceBank(path) to write")

    def _load_counters(self) -> None:
        con = self.connection
        self._next_event = first_row(con.execute("SELECT coalesce(max(event_id), 0) + 1 FROM experience_events"))[0]
        self._next_retrieval = first_row(con.execute("SELECT coalesce(max(retrieval_id), 0) + 1 FROM retrievals"))[0]

    def _ensure_index(self) -> RetrievalIndex:
        if self._index is None:
            self._load_index()
        assert self._index is not None
        return self._index

    def _load_index(self) -> None:
        table = self.connection.sql(
            f"SELECT {', '.join(EXP_COLUMNS)}, embedding FROM experiences"
        ).to_arrow_table()
        self._index = RetrievalIndex()
        if table.num_rows == 0:
            return
        emb = table.column("embedding").combine_chunks().flatten().to_numpy().reshape(-1, EMBEDDING_DIM)
        columns = [table.column(c).to_pylist() for c in EXP_COLUMNS]
        records = [row_to_experience(row) for row in zip(*columns)]
        self._index.upsert_many(records, emb.astype(np.float32))

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        """One DuckDB transaction; on error nothing is kept and the in-process index is reloaded."""
        con = self.connection
        con.execute("BEGIN")
        try:
            yield
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            self._load_counters()
            self._index = None  # rebuilt from the table on next use
            raise

    @property
    def tick(self) -> int:
        """Bank trial clock: how many trials have been maintained into this bank."""
        row = first_row(self.connection.execute("SELECT value FROM bank_meta WHERE key = 'trial_clock'"))
        return int(row[0]) if row else 0

    # ----------------------------------------------------------------- trials and steps

    @_serialised
    def record_trial(
        self,
        trial_id: str,
        task: str,
        method: str,
        policy: str,
        seed: int,
        lab_id: str,
        goal: Mapping[str, Any],
        started_lab_s: float = 0.0,
        recording: str | None = None,
    ) -> None:
        """Insert the trials row at trial start (`recording`: the MCAP path, if any)."""
        self._writable()
        try:
            self.connection.execute(
                "INSERT INTO trials (trial_id, task, method, policy, seed, lab_id, goal, recording, "
                "started_lab_s, started_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [trial_id, task, method, policy, seed, lab_id, dumps(dict(goal)), recording, started_lab_s, now()],
            )
        except duckdb.ConstraintException as exc:
            raise BankError(f"trial {trial_id!r} is already recorded; trial ids must be unique") from exc

    @_serialised
    def finish_trial(
        self, trial_id: str, success: bool, metrics: Mapping[str, Any], ended_lab_s: float | None = None
    ) -> None:
        """Complete the trials row at trial end (flushes buffered steps first)."""
        self._writable()
        self.flush()
        updated = self.connection.execute(
            "UPDATE trials SET success = ?, metrics = ?, ended_lab_s = ?, ended_at = ? WHERE trial_id = ? "
            "RETURNING trial_id",
            [bool(success), dumps(dict(metrics)), ended_lab_s, now(), trial_id],
        ).fetchall()
        if not updated:
            raise BankError(f"trial {trial_id!r} was never recorded; call record_trial at trial start")

    @_serialised
    def record_step(
        self,
        trial_id: str,
        step: int,
        action: Mapping[str, Any],
        verdict: Mapping[str, Any],
        result: Mapping[str, Any],
        t_lab: float | None = None,
    ) -> None:
        """Buffer one steps row; rows are written in batches (see `flush`).

        The gate verdict is read leniently: a step counts as blocked when the verdict says
        ``blocked: true``, ``ok/allowed/passed: false`` or ``verdict/status: "block(ed)"``;
        layer and code come from the verdict or its ``exception`` / ``block`` member.
        """
        self._writable()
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

    @_serialised
    def flush(self) -> None:
        """Write buffered steps and retrievals rows, one Arrow batch per table.

        Called at trial end, before maintain/feedback/rollback, before `sql`/`stats`, at close
        and whenever `STEP_FLUSH_ROWS` rows wait. A kill -9 loses only rows not yet flushed.
        """
        if self.read_only or self._con is None:
            return
        if self._steps:
            batch, self._steps = pa.Table.from_pylist(self._steps), []
            self._insert_batch("steps", batch, ("action", "verdict", "result"))
        if self._retrievals:
            batch, self._retrievals = pa.Table.from_pylist(self._retrievals), []
            self._insert_batch("retrievals", batch, ("features",))

    def _insert_batch(self, table: str, batch: pa.Table, json_columns: Sequence[str]) -> None:
        replace = ", ".join(f"{c}::JSON AS {c}" for c in json_columns)
        self.connection.register("_batch", batch)
        try:
            self.connection.execute(f"INSERT INTO {table} BY NAME SELECT * REPLACE ({replace}) FROM _batch")
        finally:
            self.connection.unregister("_batch")

    # ----------------------------------------------------------------- reading records

    @_serialised
    def get(self, exp_id: str) -> Experience:
        """The live experience `exp_id`; raises UnknownExperience (with advice) if absent."""
        found = self._fetch([exp_id])
        if exp_id not in found:
            raise UnknownExperience(
                f"no live experience {exp_id!r}; it may have been forgotten: see its history "
                f"(labconsole memory history {exp_id}) and roll back its DELETE event"
            )
        return found[exp_id]

    def _fetch(self, ids: Sequence[str]) -> dict[str, Experience]:
        if not ids:
            return {}
        rows = self.connection.execute(
            f"SELECT {', '.join(EXP_COLUMNS)} FROM experiences WHERE id IN (SELECT unnest(?))", [list(ids)]
        ).fetchall()
        return {r[0]: row_to_experience(r) for r in rows}

    def _by_task_kind(self, task: str, kind: str) -> list[Experience]:
        rows = self.connection.execute(
            f"SELECT {', '.join(EXP_COLUMNS)} FROM experiences WHERE task = ? AND kind = ? ORDER BY id",
            [task, kind],
        ).fetchall()
        return [row_to_experience(r) for r in rows]

    @_serialised
    def history(self, exp_id: str) -> list[dict[str, Any]]:
        """Every event of `exp_id`, oldest first (before/after decoded from JSON)."""
        cur = self.connection.execute(
            "SELECT event_id, experience_id, op, delta, score_after, reason, trial_id, step, tick, "
            "before, after, undoes, created_at FROM experience_events WHERE experience_id = ? ORDER BY event_id",
            [exp_id],
        )
        cols = [d[0] for d in cur.description]
        out = []
        for row in cur.fetchall():
            rec = dict(zip(cols, row))
            rec["before"] = loads(rec["before"])
            rec["after"] = loads(rec["after"])
            out.append(rec)
        return out

    @_serialised
    def stats(self) -> dict[str, Any]:
        """Counts of what the bank holds (records by kind and task, events by op, ...)."""
        self.flush()
        con = self.connection
        by_kind = dict(con.execute("SELECT kind, count(*) FROM experiences GROUP BY kind ORDER BY kind").fetchall())
        by_task = dict(con.execute("SELECT task, count(*) FROM experiences GROUP BY task ORDER BY task").fetchall())
        by_op = dict(con.execute("SELECT op, count(*) FROM experience_events GROUP BY op ORDER BY op").fetchall())
        score = first_row(con.execute("SELECT avg(score), min(score), max(score) FROM experiences"))
        count = lambda table: first_row(con.execute(f"SELECT count(*) FROM {table}"))[0]  # noqa: E731
        return {
            "path": self.path,
            "schema_version": schema_version(con),
            "trial_clock": self.tick,
            "experiences": sum(by_kind.values()),
            "by_kind": {k: by_kind.get(k, 0) for k in KINDS},
            "by_task": by_task,
            "events": count("experience_events"),
            "events_by_op": by_op,
            "trials": count("trials"),
            "steps": count("steps"),
            "retrievals": count("retrievals"),
            "score_mean": score[0],
            "score_min": score[1],
            "score_max": score[2],
            "max_records": self.max_records,
        }

    @_serialised
    def sql(self, query: str, params: Sequence[Any] | None = None) -> tuple[list[str], list[tuple]]:
        """Run a query on the bank's own connection: (column names, rows).

        This is how a live process lets people analyse its bank without a second writer.
        """
        self.flush()
        try:
            cur = self.connection.execute(query, params or [])
        except duckdb.Error as exc:
            raise BankError(f"query failed: {exc}") from exc
        if cur.description is None:
            return [], []
        return [d[0] for d in cur.description], cur.fetchall()

    @_serialised
    def snapshot(self, path: str | os.PathLike[str]) -> Path:
        """Write a consistent copy of the bank to a new DuckDB file others may open freely.

        Uses DuckDB's ``COPY FROM DATABASE`` inside this (the writer's) process, so it sees a
        committed state. `path` must not exist yet.
        """
        target = Path(path)
        if target.exists():
            raise BankError(f"snapshot target {target} exists; choose a new file name")
        self.flush()
        con = self.connection
        current = first_row(con.execute("SELECT current_database()"))[0]
        con.execute(f"ATTACH '{sql_str(str(target))}' AS lab_snapshot")
        try:
            con.execute(f'COPY FROM DATABASE "{current}" TO lab_snapshot')
        finally:
            con.execute("DETACH lab_snapshot")
        return target

    # ----------------------------------------------------------------- writing records

    def _write(self, records: Sequence[Experience], upsert: bool = True) -> None:
        """Upsert experiences (one Arrow batch); `upsert=False` for ids known to be new (faster)."""
        if not records:
            return
        texts = [query_text(r.goal_text, r.text) for r in records]
        emb = embed_many(texts)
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
        con = self.connection
        con.register("_exp_batch", batch)
        try:
            # created_at is left out of the conflict update: an UPDATE is not a new record.
            con.execute(
                "INSERT INTO experiences BY NAME SELECT * REPLACE ("
                "condition::JSON AS condition, payload::JSON AS payload) FROM _exp_batch b "
                + ("" if not upsert else "ON CONFLICT (id) DO UPDATE SET kind = excluded.kind, task = excluded.task, "
                "condition = excluded.condition, payload = excluded.payload, text = excluded.text, "
                "goal_text = excluded.goal_text, trial_id = excluded.trial_id, step_first = excluded.step_first, "
                "step_last = excluded.step_last, score = excluded.score, reinforcements = excluded.reinforcements, "
                "merges = excluded.merges, uses = excluded.uses, successes = excluded.successes, "
                "failures = excluded.failures, created_tick = excluded.created_tick, "
                "last_useful_tick = excluded.last_useful_tick, updated_at = excluded.updated_at, "
                "embedding = excluded.embedding")
            )
        finally:
            con.unregister("_exp_batch")
        self._pending_index.append(("upsert", records, emb))

    def _delete(self, ids: Sequence[str]) -> None:
        if ids:
            self.connection.execute("DELETE FROM experiences WHERE id IN (SELECT unnest(?))", [list(ids)])
            self._pending_index.append(("delete", list(ids), None))

    def _log(self, events: list[dict[str, Any]]) -> list[MemoryChange]:
        """Append event rows (one Arrow batch) and return them as MemoryChanges."""
        if not events:
            return []
        stamp = now()
        tick = self._tick_in_tx
        rows = []
        for ev in events:
            rows.append(
                {
                    "event_id": self._next_event,
                    "experience_id": ev["experience_id"],
                    "op": ev["op"],
                    "delta": float(ev["delta"]),
                    "score_after": ev.get("score_after"),
                    "reason": ev["reason"],
                    "trial_id": ev.get("trial_id"),
                    "step": ev.get("step"),
                    "tick": tick,
                    "before": None if ev.get("before") is None else dumps(ev["before"]),
                    "after": None if ev.get("after") is None else dumps(ev["after"]),
                    "undoes": ev.get("undoes"),
                    "created_at": stamp,
                }
            )
            self._next_event += 1
        schema = pa.schema(
            [
                ("event_id", pa.int64()), ("experience_id", pa.string()), ("op", pa.string()),
                ("delta", pa.float64()), ("score_after", pa.float64()), ("reason", pa.string()),
                ("trial_id", pa.string()), ("step", pa.int32()), ("tick", pa.int32()),
                ("before", pa.string()), ("after", pa.string()), ("undoes", pa.int64()),
                ("created_at", pa.timestamp("us")),
            ]
        )
        batch = pa.Table.from_pylist(rows, schema=schema)
        con = self.connection
        con.register("_event_batch", batch)
        try:
            con.execute(
                "INSERT INTO experience_events BY NAME SELECT * REPLACE (before::JSON AS before, after::JSON AS after) "
                "FROM _event_batch"
            )
        finally:
            con.unregister("_event_batch")
        return [
            MemoryChange(r["op"], r["experience_id"], r["delta"], r["reason"], r["event_id"], r["score_after"])
            for r in rows
        ]

    @contextmanager
    def _changing(self, advance_clock: bool = False) -> Iterator[None]:
        """A write transaction whose index updates apply only after it committed."""
        self._writable()
        self.flush()
        self._pending_index: list[tuple[str, Any, Any]] = []
        with self._transaction():
            tick = self.tick + (1 if advance_clock else 0)
            if advance_clock:
                self.connection.execute("UPDATE bank_meta SET value = ? WHERE key = 'trial_clock'", [str(tick)])
            self._tick_in_tx = tick
            yield
        pending, self._pending_index = self._pending_index, []
        for what, items, emb in pending if self._index is not None else []:
            if what == "delete":
                for exp_id in items:
                    self._index.remove(exp_id)
            elif what == "score":
                self._index.set_score(items, emb)
            else:
                self._index.upsert_many(items, emb)

    @_serialised
    def add_many(self, records: Sequence[Experience], reason: str = "import") -> int:
        """Insert records as they are (no maintenance), e.g. imports and benchmarks; one batch.

        Each gets an ADD event. Returns how many were written.
        """
        with self._changing():
            tick = self._tick_in_tx
            for r in records:
                r.created_tick = r.created_tick or tick
                r.last_useful_tick = r.last_useful_tick or tick
            self._write(records, upsert=False)
            self._log(
                [
                    {"experience_id": r.id, "op": "ADD", "delta": r.score, "score_after": r.score,
                     "reason": reason, "trial_id": r.trial_id, "after": r.to_dict()}
                    for r in records
                ]
            )
        return len(records)

    # ----------------------------------------------------------------- maintenance

    @_serialised
    def maintain(
        self, new: Sequence[Experience], used_ids: Sequence[str], success: bool, trial_id: str
    ) -> list[MemoryChange]:
        """Fold one finished trial into the bank, in one transaction; returns every change.

        Order: advance the trial clock; reinforce (success) or weaken (failure) the records the
        trial retrieved and used; merge each new experience (ADD/UPDATE/UPVOTE/DOWNVOTE, see
        `maintenance`); decay every record not useful in this trial (`forgetting`); delete
        records whose score fell below zero; delete the lowest-scored beyond `max_records`.
        """
        events: list[dict[str, Any]] = []
        with self._changing(advance_clock=True):
            tick = self._tick_in_tx
            touched: dict[str, Experience] = {}
            before: dict[str, dict[str, Any]] = {}

            def remember(exp: Experience) -> Experience:
                if exp.id not in before:
                    before[exp.id] = exp.to_dict()
                touched[exp.id] = exp
                return exp

            def vote(exp: Experience, op: str, delta: float, reason: str, useful: bool) -> None:
                snap = exp.to_dict()
                if delta > 0:
                    delta = maintenance.raised(exp.score, delta)
                exp.score += delta
                if useful:
                    exp.reinforcements += 1
                    exp.last_useful_tick = tick
                events.append({"experience_id": exp.id, "op": op, "delta": delta, "score_after": exp.score,
                               "reason": reason, "trial_id": trial_id, "before": snap, "after": exp.to_dict()})

            used = self._fetch(list(dict.fromkeys(used_ids)))
            # A record the trial used and whose own measurements contradict it (a reagent
            # strength that was right for the old bottle) did not help, even if the agent
            # recovered and the trial succeeded: it is weakened, not reinforced.
            contradicted = self._contradicted(new) if success and used else set()
            for exp_id in dict.fromkeys(used_ids):
                exp = used.get(exp_id)
                if exp is None:
                    continue  # forgotten since it was retrieved; nothing to reinforce
                remember(exp)
                exp.uses += 1
                if success and exp_id not in contradicted:
                    exp.successes += 1
                    vote(exp, "UPVOTE", maintenance.UPVOTE_DELTA, f"used in successful trial {trial_id}", True)
                elif success:
                    exp.failures += 1
                    vote(exp, "DOWNVOTE", maintenance.DOWNVOTE_DELTA,
                         f"used in trial {trial_id}, whose own measurements contradict it", False)
                else:
                    exp.failures += 1
                    vote(exp, "DOWNVOTE", maintenance.DOWNVOTE_DELTA, f"used in failed trial {trial_id}", False)

            pools: dict[tuple[str, str], list[Experience]] = {}
            for item in new:
                item.trial_id = item.trial_id or trial_id
                key = (item.task, item.kind)
                if key not in pools:
                    pools[key] = [touched.get(e.id, e) for e in self._by_task_kind(*key)]
                pool = pools[key]
                decision = maintenance.plan(item, pool)
                by_id = {e.id: e for e in pool}
                for old_id in decision.downvote:
                    vote(remember(by_id[old_id]), "DOWNVOTE", maintenance.DOWNVOTE_DELTA,
                         f"contradicted by trial {trial_id}", False)
                if decision.add is not None:
                    rec = decision.add
                    rec.score = maintenance.INITIAL_SCORE
                    rec.created_tick = rec.last_useful_tick = tick
                    rec.trial_id = rec.trial_id or trial_id
                    touched[rec.id] = rec
                    pool.append(rec)
                    events.append({"experience_id": rec.id, "op": "ADD", "delta": rec.score, "score_after": rec.score,
                                   "reason": decision.reason, "trial_id": trial_id, "after": rec.to_dict()})
                elif decision.upvote is not None:
                    vote(remember(by_id[decision.upvote]), "UPVOTE", maintenance.UPVOTE_DELTA, decision.reason, True)
                elif decision.update is not None:
                    old_id, merged = decision.update
                    remember(by_id[old_id])
                    snap = by_id[old_id].to_dict()
                    raise_by = maintenance.raised(merged.score, maintenance.UPDATE_DELTA)
                    merged.score += raise_by
                    merged.reinforcements += 1
                    merged.last_useful_tick = tick
                    touched[old_id] = merged
                    pool[pool.index(by_id[old_id])] = merged
                    events.append({"experience_id": old_id, "op": "UPDATE", "delta": raise_by,
                                   "score_after": merged.score, "reason": decision.reason, "trial_id": trial_id,
                                   "before": snap, "after": merged.to_dict()})
            self._write(list(touched.values()))
            changes = self._log(events)
            if self.forgetting:
                changes += self._forget(tick, trial_id)
            changes += self._delete_negative(trial_id)
            changes += self._enforce_bound(trial_id)
            self.connection.execute("UPDATE trials SET tick = ? WHERE trial_id = ?", [tick, trial_id])
        return changes

    def _contradicted(self, new: Sequence[Experience]) -> set[str]:
        """Ids of live records that some of `new` contradicts (a dry run of `maintenance.plan`)."""
        out: set[str] = set()
        pools: dict[tuple[str, str], list[Experience]] = {}
        for item in new:
            key = (item.task, item.kind)
            if key not in pools:
                pools[key] = self._by_task_kind(*key)
            out.update(maintenance.plan(item, pools[key]).downvote)
        return out

    def _forget(self, tick: int, trial_id: str) -> list[MemoryChange]:
        """DECAY every record whose last useful use is before this trial."""
        rows = self.connection.execute(
            "SELECT id, score, reinforcements, last_useful_tick FROM experiences "
            "WHERE last_useful_tick < ? ORDER BY id",
            [tick],
        ).fetchall()
        if not rows:
            return []
        events, ids, scores = [], [], []
        for exp_id, score, reinf, last in rows:
            delta = -forgetting.decay(tick - last, reinf)
            ids.append(exp_id)
            scores.append(score + delta)
            events.append({"experience_id": exp_id, "op": "DECAY", "delta": delta, "score_after": score + delta,
                           "reason": f"not useful for {tick - last} trial(s), retention "
                                     f"{forgetting.retention(tick - last, reinf):.3f}",
                           "trial_id": trial_id})
        batch = pa.table({"id": ids, "score": scores})
        con = self.connection
        con.register("_decay_batch", batch)
        try:
            con.execute("UPDATE experiences SET score = d.score FROM _decay_batch d WHERE experiences.id = d.id")
        finally:
            con.unregister("_decay_batch")
        for exp_id, score in zip(ids, scores):
            self._pending_index.append(("score", exp_id, score))
        return self._log(events)

    def _delete_where(self, where: str, params: list[Any], reason: str, trial_id: str | None) -> list[MemoryChange]:
        rows = self.connection.execute(f"SELECT id FROM experiences WHERE {where}", params).fetchall()
        ids = [r[0] for r in rows]
        if not ids:
            return []
        records = self._fetch(ids)
        self._delete(ids)
        return self._log(
            [{"experience_id": i, "op": "DELETE", "delta": -records[i].score, "score_after": None,
              "reason": reason if "{score" not in reason else reason.format(score=records[i].score),
              "trial_id": trial_id, "before": records[i].to_dict()} for i in ids]
        )

    def _delete_negative(self, trial_id: str | None) -> list[MemoryChange]:
        return self._delete_where("score < 0 ORDER BY id", [], "score {score:.3f} fell below zero", trial_id)

    def _enforce_bound(self, trial_id: str | None) -> list[MemoryChange]:
        if self.max_records is None:
            return []
        return self._delete_where(
            "id IN (SELECT id FROM experiences ORDER BY score DESC, last_useful_tick DESC, id OFFSET ?)",
            [self.max_records], f"bank holds more than {self.max_records} records; lowest score dropped", trial_id,
        )

    @_serialised
    def feedback(
        self,
        experience_ids: Sequence[str],
        vote: int = -1,
        reason: str = "human veto",
        trial_id: str | None = None,
        step: int | None = None,
    ) -> list[MemoryChange]:
        """Human feedback on records (a veto or edit of an action they informed): -1 weakens.

        The score moves by ``vote * FEEDBACK_STEP``; a record pushed below zero is deleted.
        """
        delta = float(vote) * maintenance.FEEDBACK_STEP
        with self._changing():
            records = self._fetch(list(dict.fromkeys(experience_ids)))
            missing = [i for i in experience_ids if i not in records]
            if missing:
                raise UnknownExperience(f"no live experience(s) {missing}; feedback was not recorded")
            events = []
            for exp in records.values():
                snap = exp.to_dict()
                applied = maintenance.raised(exp.score, delta) if delta > 0 else delta
                exp.score += applied
                events.append({"experience_id": exp.id, "op": "UPVOTE" if delta > 0 else "DOWNVOTE",
                               "delta": applied, "score_after": exp.score, "reason": reason,
                               "trial_id": trial_id, "step": step, "before": snap, "after": exp.to_dict()})
            self._write(list(records.values()))
            changes = self._log(events)
            changes += self._delete_negative(trial_id)
        return changes

    @_serialised
    def rollback(self, event_id: int) -> MemoryChange:
        """Restore the record's state from just before event `event_id`; logs a ROLLBACK event.

        Rolling back an ADD removes the record; rolling back a DELETE revives it; a DECAY gives
        back the score it took. Later changes to the record are overwritten by the restored
        state (they stay in the history, and can themselves be rolled back).
        """
        row = first_row(self.connection.execute(
            "SELECT experience_id, op, delta, score_after, before FROM experience_events WHERE event_id = ?",
            [event_id],
        ))
        if row is None:
            raise UnknownExperience(f"no event {event_id}; list a record's events with `labconsole memory history ID`")
        exp_id, op, delta, score_after, before = row
        with self._changing():
            current = self._fetch([exp_id]).get(exp_id)
            if op == "DECAY":
                if current is None:
                    raise BankError(
                        f"experience {exp_id} was deleted after event {event_id}; roll back its DELETE event first"
                    )
                target: Experience | None = Experience.from_dict(current.to_dict())
                target.score = score_after - delta
            else:
                target = None if before is None else Experience.from_dict(loads(before))
            if target is None:
                self._delete([exp_id])
            else:
                self._write([target])
            new_score = target.score if target else 0.0
            (change,) = self._log(
                [{"experience_id": exp_id, "op": "ROLLBACK", "delta": new_score - (current.score if current else 0.0),
                  "score_after": target.score if target else None, "reason": f"rollback of event {event_id} ({op})",
                  "before": current.to_dict() if current else None, "after": target.to_dict() if target else None,
                  "undoes": event_id}]
            )
        return change

    # ----------------------------------------------------------------- retrieval

    @_serialised
    def retrieve(
        self,
        task: str,
        goal_text: str,
        features: Mapping[str, float | str],
        k: int = 5,
        kinds: Iterable[str] | None = None,
        trial_id: str | None = None,
        step: int | None = None,
        log: bool = True,
    ) -> list[Retrieved]:
        """Top-`k` experiences per kind for `task`, by goal text, state features and score.

        `features` describe the lab now (e.g. {"initial_ph": 6.8, "reagent": "HCl"}). Results
        are grouped by kind (skill, strategy, safety), best first within a kind. Unless
        read-only or `log=False`, a retrievals row records the query and what it returned.
        """
        t0 = time.perf_counter()
        kinds = _check_kinds(kinds)
        index = self._ensure_index()
        hits = index.search(task, embed(goal_text), features, k, kinds, WEIGHTS)
        out = []
        for h in hits:
            exp = index.get(h.id)
            if exp is not None:
                out.append(Retrieved(exp, h.total, {"goal": h.goal, "state": h.state, "score": h.score}))
        if log and not self.read_only:
            self._log_retrieval(task, goal_text, features, kinds, k, out, trial_id, step, time.perf_counter() - t0)
        return out

    @_serialised
    def retrieve_sql(
        self, task: str, goal_text: str, features: Mapping[str, float | str], k: int = 5,
        kinds: Iterable[str] | None = None,
    ) -> list[Retrieved]:
        """Same ranking as `retrieve`, computed by one DuckDB query (slower; not logged)."""
        kinds = _check_kinds(kinds)
        sql, params = ranking_sql(embed(goal_text).tolist(), task, features, list(kinds), k)
        rows = self.connection.execute(sql, params).fetchall()
        order = {kind: i for i, kind in enumerate(kinds)}
        rows.sort(key=lambda r: (order[r[1]], -r[2], r[0]))
        found = self._fetch([r[0] for r in rows])
        return [Retrieved(found[r[0]], r[2], {"goal": r[3], "state": r[4], "score": r[5]}) for r in rows]

    def _log_retrieval(self, task, goal_text, features, kinds, k, out, trial_id, step, elapsed_s) -> None:
        # Buffered like steps: a single-row INSERT costs ~1.7 ms, more than the query itself.
        rid = self._next_retrieval
        self._next_retrieval += 1
        self._retrievals.append(
            {"retrieval_id": rid, "trial_id": trial_id, "step": step, "task": task, "goal_text": goal_text,
             "features": dumps(dict(features)), "kinds": list(kinds), "k": k,
             "experience_ids": [r.experience.id for r in out], "scores": [float(r.score) for r in out],
             "latency_ms": elapsed_s * 1000.0, "created_at": now()}
        )
        if len(self._retrievals) >= STEP_FLUSH_ROWS:
            self.flush()


def _check_kinds(kinds: Iterable[str] | None) -> list[str]:
    kinds = list(KINDS if kinds is None else kinds)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise ValueError(f"unknown kind(s) {bad}; valid kinds are {list(KINDS)}")
    return kinds
