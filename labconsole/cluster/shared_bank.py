"""One experience bank shared by a fleet of labs: a single writer, every lab a client.

DuckDB allows one writer per file, so the fleet's bank is owned by one process: on Ray the
:class:`BankWriter` actor (``SharedBank.remote``), locally a plain :class:`BankWriter`. Each
lab talks to it through :class:`ActorBank`, which has the surface the trial loop and the
continual harness use (``retrieve``, ``maintain``, ``feedback``, ``record_trial``,
``record_step``, ``finish_trial``, ``sql``, ...): any call is forwarded by name, and step rows
are batched with the next call, so a trial costs a handful of round trips.

The writer also keeps each lab's committed curve rows (in ``<bank>.fleet.jsonl`` beside the
bank), so a lab whose worker was lost resumes after its last committed trial. A trial whose
``maintain`` reached the bank but whose row did not (the worker died in between) keeps its bank
changes and is not run again: its row is rebuilt from the bank's trials table (``recovered``).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

#: Calls that return nothing the trial uses: sent with the next call that does.
BATCHED = frozenset({"record_step"})


class BankWriter:
    """Owns the fleet's bank file; serves calls by name, in the order they arrive."""

    def __init__(self, path: str, max_records: int | None = 5000, forgetting: bool = True) -> None:
        from memory import ExperienceBank

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.bank = ExperienceBank(path, max_records=max_records, forgetting=forgetting)
        self.rows_path = Path(path + ".fleet.jsonl")
        self.rows: dict[str, dict[int, dict[str, Any]]] = {}
        if self.rows_path.exists():
            for line in self.rows_path.read_text().splitlines():
                if line.strip():
                    rec = json.loads(line)
                    self.rows.setdefault(rec["lab_id"], {})[int(rec["trial"])] = rec["row"]
        self.trial_of: dict[str, tuple[str, int]] = {}  # trial_id -> (lab_id, trial seed)
        self.maintained: dict[str, dict[str, Any]] = {}  # trial_id -> what maintain was told
        self.stats: dict[str, list[float]] = {}  # method -> [calls, seconds]
        self.started = time.perf_counter()

    def call(self, method: str, args: tuple, kwargs: dict) -> Any:
        t0 = time.perf_counter()
        if method == "record_trial":
            trial_id, lab_id, seed = args[0], args[5] if len(args) > 5 else kwargs.get("lab_id"), args[4] if len(args) > 4 else kwargs.get("seed")
            self.trial_of[trial_id] = (str(lab_id), int(seed))
        out = getattr(self.bank, method)(*args, **kwargs)
        if method == "maintain":
            trial_id = args[3] if len(args) > 3 else kwargs["trial_id"]
            self.maintained[trial_id] = {"success": bool(args[2] if len(args) > 2 else kwargs["success"])}
        s = self.stats.setdefault(method, [0, 0.0])
        s[0] += 1
        s[1] += time.perf_counter() - t0
        return out

    def batch(self, calls: list[tuple[str, tuple, dict]]) -> Any:
        out = None
        for method, args, kwargs in calls:
            out = self.call(method, args, kwargs)
        return out

    def commit_row(self, lab_id: str, trial: int, row: dict[str, Any]) -> bool:
        """Record a lab's finished trial (once); the lab's resume point."""
        mine = self.rows.setdefault(lab_id, {})
        if trial in mine:
            return False
        mine[trial] = row
        with open(self.rows_path, "a") as f:
            f.write(json.dumps({"lab_id": lab_id, "trial": trial, "row": row}, default=str) + "\n")
            f.flush()
            os.fsync(f.fileno())
        return True

    def resume(self, lab_id: str, run_seed: int) -> dict[str, Any]:
        """A lab's committed rows, and trials whose maintain landed without their row."""
        rows = self.rows.get(lab_id, {})
        try:  # maintain stamps the trial's tick in its transaction: durable across a lost writer
            _, found = self.bank.sql("SELECT trial_id, seed, success FROM trials WHERE lab_id = ? AND tick IS NOT NULL", [lab_id])
        except Exception:  # a bank without ticks: what this writer saw itself still counts
            found = []
        for trial_id, seed, success in found:
            self.trial_of.setdefault(trial_id, (lab_id, int(seed)))
            self.maintained.setdefault(trial_id, {"success": None if success is None else bool(success)})
        orphans = {}
        for trial_id, (lab, seed) in self.trial_of.items():
            n = seed - run_seed * 100_000
            if lab == lab_id and trial_id in self.maintained and n not in rows:
                orphans[n] = {"trial_id": trial_id, **self.maintained[trial_id], **self._trial_metrics(trial_id)}
        return {"rows": rows, "orphans": orphans}

    def _trial_metrics(self, trial_id: str) -> dict[str, Any]:
        try:
            _, found = self.bank.sql("SELECT metrics FROM trials WHERE trial_id = ?", [trial_id])
        except Exception:  # the trials table is for analysis; a row rebuilt without it is still honest
            return {}
        if not found or found[0][0] is None:
            return {}
        metrics = found[0][0]
        return json.loads(metrics) if isinstance(metrics, str) else dict(metrics)

    def writer_stats(self) -> dict[str, Any]:
        """Calls served per method, their mean service time, and what that allows per second."""
        per = {m: {"calls": int(c), "mean_ms": round(1000 * t / c, 3) if c else None, "max_per_s": round(c / t, 1) if t else None}
               for m, (c, t) in sorted(self.stats.items())}
        calls = sum(int(c) for c, _ in self.stats.values())
        busy = sum(t for _, t in self.stats.values())
        return {"calls": calls, "busy_s": round(busy, 3), "calls_per_busy_s": round(calls / busy, 1) if busy else None,
                "alive_s": round(time.perf_counter() - self.started, 1), "by_method": per}

    def reset_stats(self) -> None:
        """Start counting calls afresh (after a warm-up call that built the retrieval index)."""
        self.stats, self.started = {}, time.perf_counter()

    def close(self) -> None:
        self.bank.close()


class ActorBank:
    """A lab's view of the shared bank: the bank's methods, forwarded to the writer by name.

    ``writer`` is a Ray actor handle of :class:`BankWriter` or, in one process, a BankWriter.
    """

    def __init__(self, writer: Any) -> None:
        self._writer = writer
        self._remote = hasattr(getattr(writer, "batch", None), "remote")
        self._pending: list[tuple[str, tuple, dict]] = []

    def _send(self, calls: list[tuple[str, tuple, dict]]) -> Any:
        if self._remote:
            import ray

            return ray.get(self._writer.batch.remote(calls))
        return self._writer.batch(calls)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)

        def forward(*args: Any, **kwargs: Any) -> Any:
            if name in BATCHED:
                self._pending.append((name, args, kwargs))
                return None
            calls, self._pending = [*self._pending, (name, args, kwargs)], []
            return self._send(calls)

        return forward

    def flush(self) -> None:
        calls, self._pending = [*self._pending, ("flush", (), {})], []
        self._send(calls)

    def close(self) -> None:
        """Send what is pending; the shared bank itself stays open (its writer closes it)."""
        if self._pending:
            self.flush()
