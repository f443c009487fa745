"""Bookkeeping of maintenance: the rules of `maintenance` and `forgetting` applied to the bank.

`maintenance` decides (pure functions over records); this module carries the decisions out
through one `changes.Change` (one transaction): it counts uses, successes and failures, moves
scores within `maintenance.MAX_SCORE`, stamps ticks, and writes an event for every change, so
each record's history explains its score. `ExperienceBank` opens the transaction and calls in.
"""

from __future__ import annotations

from typing import Any, Sequence

from . import forgetting, maintenance
from .changes import Change
from .records import BankError, Experience, MemoryChange, UnknownExperience
from .storage import loads


def maintain(
    ch: Change,
    new: Sequence[Experience],
    used_ids: Sequence[str],
    success: bool,
    trial_id: str,
    *,
    forget: bool = True,
    max_records: int | None = None,
    merge: bool = True,
) -> list[MemoryChange]:
    """Fold one finished trial into the bank (see `ExperienceBank.maintain` for the order)."""
    votes = _Votes(ch.tick, trial_id)
    _judge_used(ch, votes, new, used_ids, success, trial_id)
    if merge:
        _merge_new(ch, votes, new, trial_id)
    else:
        _add_new(ch, votes, new, trial_id)
    ch.write(list(votes.touched.values()))
    changes = ch.log(votes.events)
    if forget:
        changes += forget_unused(ch, trial_id)
    changes += delete_negative(ch, trial_id)
    changes += enforce_bound(ch, max_records, trial_id)
    ch.con.execute("UPDATE trials SET tick = ? WHERE trial_id = ?", [ch.tick, trial_id])
    return changes


class _Votes:
    """Records touched by one maintained trial and the events that explain each change."""

    def __init__(self, tick: int, trial_id: str) -> None:
        self.tick, self.trial_id = tick, trial_id
        self.touched: dict[str, Experience] = {}
        self.events: list[dict[str, Any]] = []

    def remember(self, exp: Experience) -> Experience:
        self.touched[exp.id] = exp
        return exp

    def vote(self, exp: Experience, op: str, delta: float, reason: str, useful: bool) -> None:
        snap = exp.to_dict()
        if delta > 0:
            delta = maintenance.raised(exp.score, delta)
        exp.score += delta
        if useful:
            exp.reinforcements += 1
            exp.last_useful_tick = self.tick
        self.events.append({"experience_id": exp.id, "op": op, "delta": delta, "score_after": exp.score,
                            "reason": reason, "trial_id": self.trial_id, "before": snap, "after": exp.to_dict()})


def _judge_used(
    ch: Change, votes: _Votes, new: Sequence[Experience], used_ids: Sequence[str], success: bool, trial_id: str
) -> None:
    """Reinforce the records a successful trial used; weaken those of a failed one."""
    used = ch.fetch(list(dict.fromkeys(used_ids)))
    # A record the trial used and whose own measurements contradict it (a reagent strength that
    # was right for the old bottle) did not help, even if the agent recovered and the trial
    # succeeded: it is weakened, not reinforced.
    contradicted = _contradicted(ch, new) if success and used else set()
    for exp_id in dict.fromkeys(used_ids):
        exp = used.get(exp_id)
        if exp is None:
            continue  # forgotten since it was retrieved; nothing to reinforce
        votes.remember(exp)
        exp.uses += 1
        if success and exp_id not in contradicted:
            exp.successes += 1
            votes.vote(exp, "UPVOTE", maintenance.UPVOTE_DELTA, f"used in successful trial {trial_id}", True)
        elif success:
            exp.failures += 1
            votes.vote(exp, "DOWNVOTE", maintenance.DOWNVOTE_DELTA,
                       f"used in trial {trial_id}, whose own measurements contradict it", False)
        elif _kept_its_rule(ch, exp, trial_id):
            # A safety record warns of one gate rule; a trial that failed for another reason (a
            # tube out of reach: nothing to do but stop) without tripping that rule is not its
            # failure. Weakening it would forget the lesson that kept the block away.
            votes.vote(exp, "UPVOTE", maintenance.UPVOTE_DELTA,
                       f"used in trial {trial_id}, which failed without tripping its rule {exp.condition['code']}", True)
        else:
            exp.failures += 1
            votes.vote(exp, "DOWNVOTE", maintenance.DOWNVOTE_DELTA, f"used in failed trial {trial_id}", False)


def _kept_its_rule(ch: Change, exp: Experience, trial_id: str) -> bool:
    """A safety record naming a gate rule, used in a trial none of whose steps that rule blocked."""
    code = exp.condition.get("code") if exp.kind == "safety" else None
    if not code:
        return False
    rows = ch.con.execute("SELECT count(*) FROM steps WHERE trial_id = ? AND blocked AND gate_code = ?", [trial_id, code]).fetchall()
    return bool(rows) and rows[0][0] == 0


def _add(ch: Change, votes: _Votes, rec: Experience, reason: str, trial_id: str) -> None:
    """ADD ``rec`` as a fresh record of this tick."""
    rec.score = maintenance.INITIAL_SCORE
    rec.created_tick = rec.last_useful_tick = ch.tick
    rec.trial_id = rec.trial_id or trial_id
    votes.touched[rec.id] = rec
    votes.events.append({"experience_id": rec.id, "op": "ADD", "delta": rec.score, "score_after": rec.score,
                         "reason": reason, "trial_id": trial_id, "after": rec.to_dict()})


def _add_new(ch: Change, votes: _Votes, new: Sequence[Experience], trial_id: str) -> None:
    """ADD every new experience as it is: the store-all bank the paper compares against."""
    for rec in new:
        _add(ch, votes, rec, "store-all: added without merging", trial_id)


def _merge_new(ch: Change, votes: _Votes, new: Sequence[Experience], trial_id: str) -> None:
    """ADD, UPDATE, UPVOTE or DOWNVOTE for each new experience, as `maintenance.plan` decides."""
    pools: dict[tuple[str, str], list[Experience]] = {}
    for item in new:
        item.trial_id = item.trial_id or trial_id
        key = (item.task, item.kind)
        if key not in pools:
            pools[key] = [votes.touched.get(e.id, e) for e in ch.by_task_kind(*key)]
        pool = pools[key]
        decision = maintenance.plan(item, pool)
        by_id = {e.id: e for e in pool}
        for old_id in decision.downvote:
            votes.vote(votes.remember(by_id[old_id]), "DOWNVOTE", maintenance.DOWNVOTE_DELTA,
                       f"contradicted by trial {trial_id}", False)
        if decision.add is not None:
            _add(ch, votes, decision.add, decision.reason, trial_id)
            pool.append(decision.add)
        elif decision.upvote is not None:
            votes.vote(votes.remember(by_id[decision.upvote]), "UPVOTE", maintenance.UPVOTE_DELTA, decision.reason, True)
        elif decision.update is not None:
            old_id, merged = decision.update
            snap = votes.remember(by_id[old_id]).to_dict()
            raise_by = maintenance.raised(merged.score, maintenance.UPDATE_DELTA)
            merged.score += raise_by
            merged.reinforcements += 1
            merged.last_useful_tick = ch.tick
            votes.touched[old_id] = merged
            pool[pool.index(by_id[old_id])] = merged
            votes.events.append({"experience_id": old_id, "op": "UPDATE", "delta": raise_by,
                                 "score_after": merged.score, "reason": decision.reason, "trial_id": trial_id,
                                 "before": snap, "after": merged.to_dict()})


def _contradicted(ch: Change, new: Sequence[Experience]) -> set[str]:
    """Ids of live records that some of `new` contradicts (a dry run of `maintenance.plan`)."""
    out: set[str] = set()
    pools: dict[tuple[str, str], list[Experience]] = {}
    for item in new:
        key = (item.task, item.kind)
        if key not in pools:
            pools[key] = ch.by_task_kind(*key)
        out.update(maintenance.plan(item, pools[key]).downvote)
    return out


def forget_unused(ch: Change, trial_id: str) -> list[MemoryChange]:
    """DECAY every record of this trial's task whose last useful use is before this trial.

    Forgetting counts the trials in which a record could have helped: a pH record is not
    unused while the lab pours, so only records of the trial's own task decay, and the gap is
    the number of that task's trials since the record was last useful. (A trial the bank has
    no row for, e.g. a bare `maintain` call, counts every trial, as one task would.)
    """
    found = ch.con.execute("SELECT task FROM trials WHERE trial_id = ?", [trial_id]).fetchall()
    task = found[0][0] if found else None
    if task is None:
        rows = ch.con.execute(
            "SELECT id, score, reinforcements, ? - last_useful_tick FROM experiences "
            "WHERE last_useful_tick < ? ORDER BY id",
            [ch.tick, ch.tick],
        ).fetchall()
    else:
        # Gap: this task's maintained trials after the last useful use, plus this one.
        rows = ch.con.execute(
            "SELECT e.id, e.score, e.reinforcements, 1 + ("
            "  SELECT count(*) FROM trials t WHERE t.task = e.task AND t.tick > e.last_useful_tick "
            "  AND t.tick < ? AND t.trial_id <> ?) "
            "FROM experiences e WHERE e.task = ? AND e.last_useful_tick < ? ORDER BY e.id",
            [ch.tick, trial_id, task, ch.tick],
        ).fetchall()
    if not rows:
        return []
    events, ids, scores = [], [], []
    for exp_id, score, reinf, gap in rows:
        gap = int(gap)
        delta = -forgetting.decay(gap, reinf)
        ids.append(exp_id)
        scores.append(score + delta)
        events.append({"experience_id": exp_id, "op": "DECAY", "delta": delta, "score_after": score + delta,
                       "reason": f"not useful for {gap} {task + ' ' if task else ''}trial(s), retention "
                                 f"{forgetting.retention(gap, reinf):.3f}",
                       "trial_id": trial_id})
    ch.set_scores(ids, scores)
    return ch.log(events)


def _delete_where(ch: Change, where: str, params: list[Any], reason: str, trial_id: str | None) -> list[MemoryChange]:
    ids = [r[0] for r in ch.con.execute(f"SELECT id FROM experiences WHERE {where}", params).fetchall()]
    if not ids:
        return []
    records = ch.fetch(ids)
    ch.delete(ids)
    return ch.log(
        [{"experience_id": i, "op": "DELETE", "delta": -records[i].score, "score_after": None,
          "reason": reason if "{score" not in reason else reason.format(score=records[i].score),
          "trial_id": trial_id, "before": records[i].to_dict()} for i in ids]
    )


def delete_negative(ch: Change, trial_id: str | None) -> list[MemoryChange]:
    """DELETE every record whose score fell below zero."""
    return _delete_where(ch, "score < 0 ORDER BY id", [], "score {score:.3f} fell below zero", trial_id)


def enforce_bound(ch: Change, max_records: int | None, trial_id: str | None) -> list[MemoryChange]:
    """DELETE the lowest-scored records beyond `max_records` (None: unbounded)."""
    if max_records is None:
        return []
    return _delete_where(
        ch, "id IN (SELECT id FROM experiences ORDER BY score DESC, last_useful_tick DESC, id OFFSET ?)",
        [max_records], f"bank holds more than {max_records} records; lowest score dropped", trial_id,
    )


def feedback(
    ch: Change, experience_ids: Sequence[str], vote: int, reason: str, trial_id: str | None, step: int | None
) -> list[MemoryChange]:
    """A person's vote on records: the score moves by ``vote * FEEDBACK_STEP``; below zero deletes."""
    delta = float(vote) * maintenance.FEEDBACK_STEP
    records = ch.fetch(list(dict.fromkeys(experience_ids)))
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
    ch.write(list(records.values()))
    return ch.log(events) + delete_negative(ch, trial_id)


def event_row(con: Any, event_id: int) -> tuple[str, str, float, float | None, Any]:
    """(experience_id, op, delta, score_after, before) of event `event_id`, or UnknownExperience."""
    row = con.execute(
        "SELECT experience_id, op, delta, score_after, before FROM experience_events WHERE event_id = ?",
        [event_id],
    ).fetchone()
    if row is None:
        raise UnknownExperience(f"no event {event_id}; list a record's events with `labconsole memory history ID`")
    return row


def rollback(ch: Change, event_id: int, row: tuple[str, str, float, float | None, Any]) -> MemoryChange:
    """Restore a record to its state just before event `event_id` (its `event_row`)."""
    exp_id, op, delta, score_after, before = row
    current = ch.fetch([exp_id]).get(exp_id)
    if op == "DECAY":
        if current is None:
            raise BankError(f"experience {exp_id} was deleted after event {event_id}; roll back its DELETE event first")
        target: Experience | None = Experience.from_dict(current.to_dict())
        target.score = score_after - delta
    else:
        target = None if before is None else Experience.from_dict(loads(before))
    if target is None:
        ch.delete([exp_id])
    else:
        ch.write([target])
    new_score = target.score if target else 0.0
    (change,) = ch.log(
        [{"experience_id": exp_id, "op": "ROLLBACK", "delta": new_score - (current.score if current else 0.0),
          "score_after": target.score if target else None, "reason": f"rollback of event {event_id} ({op})",
          "before": current.to_dict() if current else None, "after": target.to_dict() if target else None,
          "undoes": event_id}]
    )
    return change


def add_unmaintained(ch: Change, records: Sequence[Experience], reason: str) -> int:
    """Insert records as they are (imports, benchmarks), each with an ADD event."""
    for r in records:
        r.created_tick = r.created_tick or ch.tick
        r.last_useful_tick = r.last_useful_tick or ch.tick
    ch.write(records, upsert=False)
    ch.log([{"experience_id": r.id, "op": "ADD", "delta": r.score, "score_after": r.score,
             "reason": reason, "trial_id": r.trial_id, "after": r.to_dict()} for r in records])
    return len(records)
