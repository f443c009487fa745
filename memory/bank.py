"""The experience bank: one DuckDB file, one writer, every change an event.

`ExperienceBank` owns the write connection. Analysis of a live bank goes through this object
(`sql`) or through a read-only copy (`snapshot`), because DuckDB allows a single writer per file.
"""

from __future__ import annotations

import functools
import os
import secrets
import shutil
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import duckdb
import numpy as np

from . import bookkeeping, changes, guard, maintenance
from .changes import Change
from .embedding import EMBEDDING_DIM, embed
from .index import RetrievalIndex
from .records import KINDS, BankError, Experience, MemoryChange, Retrieved, UnknownExperience
from .retrieval import WEIGHTS, ranking_sql
from .schema import ensure_schema, first_row, schema_version
from .storage import EXP_COLUMNS, loads, open_connection, row_to_experience, sql_str
from .trial_log import TrialLog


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
        merge: fold each new experience into a similar record (default). Off: every new
            experience is added as it is (the paper's store-all bank, to measure what merging
            and forgetting buy).
    """

    def __init__(
        self,
        path: str | os.PathLike[str] = ":memory:",
        *,
        read_only: bool = False,
        max_records: int | None = maintenance.DEFAULT_MAX_RECORDS,
        forgetting: bool = True,
        merge: bool = True,
    ) -> None:
        self.path = str(path)
        self.read_only = read_only
        self.max_records = max_records
        self.forgetting = forgetting
        self.merge = merge
        self._lock = threading.RLock()
        # The one folder besides its own file this connection may write: its snapshots
        # (created on first use, private to this process; the name is not guessable).
        self._snapshot_dir = None if read_only else os.path.join(tempfile.gettempdir(), f"labbank-snap-{os.getpid()}-{secrets.token_hex(8)}")
        self._con = open_connection(self.path, read_only, private_dir=self._snapshot_dir)
        try:
            self._check_and_prepare()
        except BaseException:
            self._con.close()
            raise
        self._trial_log = TrialLog(lambda: self.connection)
        # Built on first retrieval: `labconsole sql` and maintenance never need it.
        self._index: RetrievalIndex | None = None
        self._load_counters()

    # ----------------------------------------------------------------- plumbing

    def _check_and_prepare(self) -> None:
        """Refuse a file that is not a usable bank (memory/guard.py); create or migrate the schema."""
        con, where = self._con, self.path
        state = guard.verify_catalogue(con, where, writable=not self.read_only)
        if self.read_only:
            guard.shadow_views(con)  # the file's own views are never run
        elif state == "new":
            ensure_schema(con)
        else:
            guard.verify_rows(con, where)  # before a migration touches the rows
            ensure_schema(con)
        guard.verify_rows(con, where)

    @_serialised
    def close(self) -> None:
        """Flush buffered steps and close the connection (idempotent)."""
        if self._con is None:
            return
        if not self.read_only:
            self.flush()
        self._con.close()
        self._con = None  # type: ignore[assignment]
        if self._snapshot_dir is not None:
            shutil.rmtree(self._snapshot_dir, ignore_errors=True)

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
        self._trial_log.load_counter()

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

    # ----------------------------------------------------------------- trials and steps (trial_log)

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
        self._trial_log.record_trial(trial_id, task, method, policy, seed, lab_id, goal, started_lab_s, recording)

    @_serialised
    def finish_trial(
        self, trial_id: str, success: bool, metrics: Mapping[str, Any], ended_lab_s: float | None = None
    ) -> None:
        """Complete the trials row at trial end (flushes buffered steps first)."""
        self._writable()
        self._trial_log.finish_trial(trial_id, success, metrics, ended_lab_s)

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
        self._trial_log.record_step(trial_id, step, action, verdict, result, t_lab)

    @_serialised
    def flush(self) -> None:
        """Write buffered steps and retrievals rows, one Arrow batch per table.

        Called at trial end, before maintain/feedback/rollback, before `sql`/`stats`, at close
        and whenever `trial_log.STEP_FLUSH_ROWS` rows wait. A kill -9 loses only rows not yet flushed.
        """
        if self.read_only or self._con is None:
            return
        self._trial_log.flush()

    # ----------------------------------------------------------------- reading records

    @_serialised
    def get(self, exp_id: str) -> Experience:
        """The live experience `exp_id`; raises UnknownExperience (with advice) if absent."""
        found = changes.fetch(self.connection, [exp_id])
        if exp_id not in found:
            raise UnknownExperience(
                f"no live experience {exp_id!r}; it may have been forgotten: see its history "
                f"(labconsole memory history {exp_id}) and roll back its DELETE event"
            )
        return found[exp_id]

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
            "merge": self.merge,
        }

    def sql(self, query: str, params: Sequence[Any] | None = None) -> tuple[list[str], list[tuple]]:
        """Run one read-only query: (column names, rows).

        It runs on a snapshot through a separate read-only, locked-down connection, never on
        the writer's (memory/readonly.py); writes go through the bank's API only.
        """
        from .readonly import query_live

        return query_live(self, query, params)

    @_serialised
    def snapshot(self, path: str | os.PathLike[str]) -> Path:
        """Write a consistent copy of the bank to a new DuckDB file others may open freely.

        Uses DuckDB's ``COPY FROM DATABASE`` inside this (the writer's) process, so it sees a
        committed state. `path` must not exist yet.
        """
        target = Path(path)
        if target.exists():
            raise BankError(f"snapshot target {target} exists; choose a new file name")
        self._writable()
        self.flush()
        con = self.connection
        current = first_row(con.execute("SELECT current_database()"))[0]
        # External access is off (memory/guard.py) but for this one private folder: copy the
        # database there, then move the finished file to where it was asked for.
        assert self._snapshot_dir is not None
        os.makedirs(self._snapshot_dir, mode=0o700, exist_ok=True)
        staged = Path(self._snapshot_dir) / f"snapshot-{secrets.token_hex(4)}.duckdb"
        con.execute(f"ATTACH '{sql_str(str(staged))}' AS lab_snapshot")
        try:
            con.execute(f'COPY FROM DATABASE "{current}" TO lab_snapshot')
        finally:
            con.execute("DETACH lab_snapshot")
        try:
            shutil.move(str(staged), str(target))
        finally:
            for leftover in Path(self._snapshot_dir).iterdir():
                leftover.unlink(missing_ok=True)
        return target

    # ----------------------------------------------------------------- changing records (bookkeeping)

    @contextmanager
    def _changing(self, advance_clock: bool = False) -> Iterator[Change]:
        """A write transaction; the retrieval index learns of its writes only once it committed."""
        self._writable()
        self.flush()
        with self._transaction():
            tick = self.tick + (1 if advance_clock else 0)
            if advance_clock:
                self.connection.execute("UPDATE bank_meta SET value = ? WHERE key = 'trial_clock'", [str(tick)])
            change = Change(self.connection, tick, self._next_event)
            yield change
            self._next_event = change.next_event
        change.apply_to(self._index)

    @_serialised
    def add_many(self, records: Sequence[Experience], reason: str = "import") -> int:
        """Insert records as they are (no maintenance), e.g. imports and benchmarks; one batch.

        Each gets an ADD event. Returns how many were written.
        """
        with self._changing() as ch:
            return bookkeeping.add_unmaintained(ch, records, reason)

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
        with self._changing(advance_clock=True) as ch:
            return bookkeeping.maintain(ch, new, used_ids, success, trial_id,
                                        forget=self.forgetting, max_records=self.max_records, merge=self.merge)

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
        with self._changing() as ch:
            return bookkeeping.feedback(ch, experience_ids, vote, reason, trial_id, step)

    @_serialised
    def rollback(self, event_id: int) -> MemoryChange:
        """Restore the record's state from just before event `event_id`; logs a ROLLBACK event.

        Rolling back an ADD removes the record; rolling back a DELETE revives it; a DECAY gives
        back the score it took. Later changes to the record are overwritten by the restored
        state (they stay in the history, and can themselves be rolled back).
        """
        row = bookkeeping.event_row(self.connection, event_id)
        with self._changing() as ch:
            return bookkeeping.rollback(ch, event_id, row)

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
            self._trial_log.record_retrieval(task, goal_text, features, kinds, k, out, trial_id, step, t0)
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
        found = changes.fetch(self.connection, [r[0] for r in rows])
        return [Retrieved(found[r[0]], r[2], {"goal": r[3], "state": r[4], "score": r[5]}) for r in rows]


def _check_kinds(kinds: Iterable[str] | None) -> list[str]:
    kinds = list(KINDS if kinds is None else kinds)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise ValueError(f"unknown kind(s) {bad}; valid kinds are {list(KINDS)}")
    return kinds
