"""In-process numpy index of the bank, for fast top-K retrieval.

Why not rank in SQL? Measured on the 2-core dev box with DuckDB 2.0.1 at 100k records,
``array_cosine_similarity`` plus the state kernel in one query took ~48 ms p50 even with a
task prefilter (28 ms for the cosine alone), far from the 5 ms target. A numpy matrix per
task scores the same formula in a few milliseconds. The SQL form stays available
(`retrieval.ranking_sql`, `ExperienceBank.retrieve_sql`) for analysis, and a test pins that
both rank alike.

Two more things keep a query in budget at 100k records. The index keeps the records
themselves, so a hit costs no DuckDB round trip (~4 ms for 15 rows). And the text cosine (the
memory-bound part: 40k x 256 floats for one task) is computed only where it can still matter:
the cheap state + score part bounds every row's total from above (cosine <= 1), so after
scoring the best rows by that part exactly, only rows whose bound beats the current k-th total
are scored. The result is exactly the full scan's.

Consistency: the bank is the only writer of its file. It loads the index from the table when
it opens and, after every committed write, applies exactly the rows that changed. Nothing
else writes through this object, so it cannot drift from the table it mirrors.
"""

from __future__ import annotations


from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from .embedding import EMBEDDING_DIM
from .records import KINDS, Experience
from .similarity import categorical, feature_scale, is_numeric

_KIND_CODE = {k: i for i, k in enumerate(KINDS)}
#: Kinds with fewer rows than this are simply scanned in full.
_FULL_SCAN_BELOW = 2048


@dataclass
class Hit:
    """A scored row of the index, before the experience itself is fetched."""

    id: str
    kind: str
    total: float
    goal: float
    state: float
    score: float


@dataclass
class _TaskBlock:
    """Rows of one task. Rows are never moved; deleted rows are marked dead and reused."""

    capacity: int = 64
    size: int = 0
    ids: list[str | None] = field(default_factory=list)
    records: list[Experience | None] = field(default_factory=list)
    row_of: dict[str, int] = field(default_factory=dict)
    free: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.emb = np.zeros((self.capacity, EMBEDDING_DIM), dtype=np.float32)
        self.kind = np.full(self.capacity, -1, dtype=np.int8)
        self.score = np.zeros(self.capacity, dtype=np.float64)
        self.alive = np.zeros(self.capacity, dtype=bool)
        self.num: dict[str, np.ndarray] = {}
        self.cat: dict[str, np.ndarray] = {}

    def _grow(self, need: int) -> None:
        if need <= self.capacity:
            return
        new = max(need, self.capacity * 2)

        def grown(a: np.ndarray, fill: Any) -> np.ndarray:
            out = np.full((new, *a.shape[1:]), fill, dtype=a.dtype)
            out[: self.capacity] = a
            return out

        self.emb = grown(self.emb, 0.0)
        self.kind = grown(self.kind, -1)
        self.score = grown(self.score, 0.0)
        self.alive = grown(self.alive, False)
        self.num = {k: grown(v, np.nan) for k, v in self.num.items()}
        self.cat = {k: grown(v, -1) for k, v in self.cat.items()}
        self.capacity = new

    def allocate(self, n: int) -> np.ndarray:
        rows = [self.free.pop() for _ in range(min(n, len(self.free)))]
        fresh = n - len(rows)
        if fresh:
            self._grow(self.size + fresh)
            rows.extend(range(self.size, self.size + fresh))
            self.ids.extend([None] * fresh)
            self.records.extend([None] * fresh)
            self.size += fresh
        return np.asarray(rows, dtype=np.int64)

    def column(self, store: dict[str, np.ndarray], name: str, fill: Any, dtype: Any) -> np.ndarray:
        if name not in store:
            store[name] = np.full(self.capacity, fill, dtype=dtype)
        return store[name]


class RetrievalIndex:
    """Embeddings, kinds, scores and condition features of every live experience, by task."""

    def __init__(self) -> None:
        self._blocks: dict[str, _TaskBlock] = {}
        self._task_of: dict[str, str] = {}
        self._vocab: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self._task_of)

    def __contains__(self, exp_id: str) -> bool:
        return exp_id in self._task_of

    def _code(self, value: Any) -> int:
        return self._vocab.setdefault(categorical(value), len(self._vocab))

    def get(self, exp_id: str) -> Experience | None:
        """A copy of the cached record, or None."""
        task = self._task_of.get(exp_id)
        if task is None:
            return None
        block = self._blocks[task]
        rec = block.records[block.row_of[exp_id]]
        return rec.copy() if rec is not None else None

    def upsert_many(self, records: list[Experience], embeddings: np.ndarray) -> None:
        """Insert or replace rows (bulk: one allocation per task); keeps copies of `records`."""
        ids = [r.id for r in records]
        tasks = [r.task for r in records]
        kinds = [r.kind for r in records]
        scores = [r.score for r in records]
        conditions = [r.condition for r in records]
        for exp_id in ids:
            if exp_id in self._task_of:
                self.remove(exp_id)
        by_task: dict[str, list[int]] = {}
        for i, task in enumerate(tasks):
            by_task.setdefault(task, []).append(i)
        for task, idx in by_task.items():
            block = self._blocks.setdefault(task, _TaskBlock())
            rows = block.allocate(len(idx))
            sel = np.asarray(idx)
            block.emb[rows] = embeddings[sel]
            block.kind[rows] = [_KIND_CODE[kinds[i]] for i in idx]
            block.score[rows] = [scores[i] for i in idx]
            block.alive[rows] = True
            for row, i in zip(rows.tolist(), idx):
                block.ids[row] = ids[i]
                block.records[row] = records[i].copy()
                block.row_of[ids[i]] = row
                self._task_of[ids[i]] = task
                for name, value in conditions[i].items():
                    if is_numeric(value):
                        block.column(block.num, name, np.nan, np.float64)[row] = float(value)
                    elif value is not None:
                        block.column(block.cat, name, -1, np.int32)[row] = self._code(value)

    def remove(self, exp_id: str) -> None:
        """Drop a row (no-op if absent)."""
        task = self._task_of.pop(exp_id, None)
        if task is None:
            return
        block = self._blocks[task]
        row = block.row_of.pop(exp_id)
        block.ids[row] = None
        block.records[row] = None
        block.alive[row] = False
        block.kind[row] = -1
        for col in block.num.values():
            col[row] = np.nan
        for col in block.cat.values():
            col[row] = -1
        block.free.append(row)

    def set_score(self, exp_id: str, score: float) -> None:
        task = self._task_of.get(exp_id)
        if task is not None:
            block = self._blocks[task]
            row = block.row_of[exp_id]
            block.score[row] = score
            rec = block.records[row]
            if rec is not None:
                rec.score = score

    def search(
        self,
        task: str,
        query: np.ndarray,
        features: Mapping[str, Any],
        k: int,
        kinds: Iterable[str],
        weights: tuple[float, float, float],
    ) -> list[Hit]:
        """Top-`k` rows per kind of `task`, scored as `retrieval.combine` does."""
        block = self._blocks.get(task)
        if block is None or block.size == 0:
            return []
        n = block.size
        features = {name: q for name, q in features.items() if q is not None}
        state = np.zeros(n, dtype=np.float64)
        for name, q in features.items():
            if is_numeric(q):
                col = block.num.get(name)
                if col is None:
                    continue
                z = (col[:n] - float(q)) / feature_scale(name, float(q))
                sim = np.exp(-0.5 * z * z)
                state += np.where(np.isnan(sim), 0.0, sim)
            else:
                col = block.cat.get(name)
                code = self._vocab.get(categorical(q))
                if col is None or code is None:
                    continue
                state += col[:n] == code
        state = state / len(features) if features else np.ones(n)
        raw = block.score[:n]
        squashed = np.where(raw > 0, raw / (1.0 + np.abs(raw)), 0.0)
        wg, ws, wr = weights
        partial = ws * state + wr * squashed
        hits: list[Hit] = []
        for kind in kinds:
            rows = np.flatnonzero(block.alive[:n] & (block.kind[:n] == _KIND_CODE[kind]))
            if rows.size == 0:
                continue
            goal = self._bounded_goal(block, rows, partial[rows], query, k, wg)
            total = wg * goal + partial[rows]
            scored = np.flatnonzero(~np.isnan(goal))
            if scored.size > k:
                scored = scored[np.argpartition(-total[scored], k - 1)[:k]]
            # Ties broken by id so results are deterministic across runs.
            order = sorted(scored.tolist(), key=lambda j: (-total[j], block.ids[rows[j]]))
            for j in order:
                r = int(rows[j])
                hits.append(Hit(block.ids[r], kind, float(total[j]), float(goal[j]), float(state[r]), float(squashed[r])))
        return hits

    @staticmethod
    def _bounded_goal(
        block: _TaskBlock, rows: np.ndarray, partial: np.ndarray, query: np.ndarray, k: int, wg: float
    ) -> np.ndarray:
        """Goal cosine (clipped at 0) for every row that can reach the top `k`; NaN elsewhere."""
        goal = np.full(rows.size, np.nan)
        if rows.size <= max(4 * k, _FULL_SCAN_BELOW):
            goal[:] = np.maximum(block.emb[rows] @ query, 0.0)
            return goal
        # Exact first pass on the rows with the best state + score part ...
        first = np.argpartition(-partial, 4 * k)[: 4 * k]
        goal[first] = np.maximum(block.emb[rows[first]] @ query, 0.0)
        kth = np.partition(-(wg * goal[first] + partial[first]), k - 1)[k - 1] * -1.0
        # ... then every row whose upper bound (cosine = 1) could still beat the k-th total.
        rest = np.flatnonzero((partial + wg > kth) & np.isnan(goal))
        if rest.size:
            goal[rest] = np.maximum(block.emb[rows[rest]] @ query, 0.0)
        return goal


