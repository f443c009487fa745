"""A continual run that was killed, found again in its bank: where to go on from.

Trial ``n`` of a run has the seed ``trial_seed(cfg, n)`` (the run seed and ``n``) and the goal
``trial_goal(cfg, n)``, so the bank's ``trials`` rows say which trials of this run (same method,
lab, task and run seed) it holds and how far each got:

- **finished**: its row ended (``success`` set), or its learning was folded in (``tick`` set:
  the outer loop maintains the bank before the row's end is written; running it again would
  learn from it twice);
- **unfinished**: neither (the process died in the trial). Such a row is marked interrupted
  (``metrics.interrupted``; ``success`` stays NULL, the outcome unknown), so the next reader
  tells it from a trial still running.

A run resumes after its last finished trial when the finished ones are exactly the plan's first
trials; anything else (a gap, a trial of another plan: other targets or tolerance) is refused
with a message naming ``--start``. The hidden profile's drift is a function of the trial number,
so the resumed run's lab is the one an uninterrupted run would have (``iter_evolution(resumed=True)``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from labconsole.experiments.continual import EvolveConfig, trial_goal, trial_seed

if TYPE_CHECKING:
    from memory import ExperienceBank

#: Trial numbers of one run share ``seed // SEED_STRIDE`` (``trial_seed``: seed * 100000 + n).
SEED_STRIDE = 100_000
INTERRUPTED = "the process running this trial ended before the trial did (found by labconsole evolve)"


@dataclass(frozen=True)
class RunInBank:
    """What a bank holds of one continual run (trial numbers, trial ids)."""

    finished: tuple[int, ...]
    unfinished: tuple[str, ...]
    #: Trial numbers whose row's goal is not this plan's (another --targets, --target, tolerance).
    other_plan: tuple[int, ...]


@dataclass(frozen=True)
class Resume:
    """Where the run goes on: ``first_trial`` and how many trials are left, or ``refusal``."""

    first_trial: int
    trials: int
    finished: tuple[int, ...] = ()
    unfinished: tuple[str, ...] = ()
    refusal: str | None = None

    @property
    def resumed(self) -> bool:
        return bool(self.finished)


def _same_goal(stored: Any, cfg: EvolveConfig, n: int) -> bool:
    try:
        goal = json.loads(stored) if isinstance(stored, str) else stored
    except ValueError:
        return False
    want = trial_goal(cfg, n).to_dict()
    keys = ("task", "target_ph", "ph_tolerance", "target_ec_us_cm", "ec_tolerance_us_cm")
    return isinstance(goal, dict) and all(goal.get(k) == want.get(k) for k in keys)


def run_in_bank(bank: ExperienceBank, cfg: EvolveConfig) -> RunInBank:
    """The trials of the run ``cfg`` (any trial number) that ``bank`` holds."""
    lo = cfg.seed * SEED_STRIDE
    _, rows = bank.sql("SELECT trial_id, seed, goal, success IS NOT NULL, coalesce(TRY_CAST(json_extract(metrics, '$.interrupted') AS BOOLEAN), false), "
                       "tick IS NOT NULL FROM trials WHERE method = ? AND lab_id = ? AND task = ? AND seed > ? AND seed < ? ORDER BY seed",
                       [cfg.method, cfg.lab_id, cfg.task, lo, lo + SEED_STRIDE])
    finished, unfinished, other = set(), [], set()
    for trial_id, seed, goal, ended, interrupted, learned in rows:
        n = int(seed) - lo
        if trial_seed(cfg, n) != seed:
            continue
        if not _same_goal(goal, cfg, n):
            other.add(n)
        elif (ended and not interrupted) or learned:
            finished.add(n)
        elif not ended and not interrupted:  # a row marked before keeps its first reason
            unfinished.append(str(trial_id))
    return RunInBank(tuple(sorted(finished)), tuple(unfinished), tuple(sorted(other)))


def resume_point(found: RunInBank, cfg: EvolveConfig, *, start_given: bool) -> Resume:
    """Where the run ``cfg`` goes on, given what its bank holds of it.

    ``start_given``: the person chose the first trial (``--start``): that choice stands, unless
    the bank already holds one of the trials it would run.
    """
    first, last = cfg.first_trial, cfg.first_trial + cfg.trials - 1
    planned = set(range(first, last + 1))
    if found.other_plan and planned & set(found.other_plan):
        n = min(planned & set(found.other_plan))
        return Resume(first, cfg.trials, refusal=f"the bank holds trial {n} of seed {cfg.seed} with another goal (another --target, --targets "
                      f"or --tolerance than this run's): give another --memory, or --start N after the trials it holds")
    if start_given:
        clash = sorted(planned & set(found.finished))
        if clash:
            return Resume(first, cfg.trials, refusal=f"the bank already holds trial{'s' if len(clash) > 1 else ''} {_span(clash)} of this run "
                          f"(seed {cfg.seed}, {cfg.method}); --start {first} would run {'them' if len(clash) > 1 else 'it'} again: "
                          f"give --start {max(found.finished) + 1}, or leave --start out to resume")
        return Resume(first, cfg.trials, unfinished=found.unfinished)
    if not found.finished:
        return Resume(first, cfg.trials, unfinished=found.unfinished)
    done = [n for n in found.finished if n >= first]
    expected = list(range(first, first + len(done)))
    if done != expected:
        missing = sorted(set(range(first, max(done) + 1)) - set(done))
        return Resume(first, cfg.trials, refusal=f"the bank holds trials {_span(done)} of this run (seed {cfg.seed}, {cfg.method}) but not "
                      f"{_span(missing)}: it cannot go on after its last finished trial; give --start N to choose the first trial")
    k = len(done)
    return Resume(first + k, max(cfg.trials - k, 0), finished=tuple(done), unfinished=found.unfinished)


def _span(ns: list[int]) -> str:
    """1, 2, 3, 5 -> "1-3, 5"."""
    out, run = [], [ns[0]] if ns else []
    for n in ns[1:]:
        if n == run[-1] + 1:
            run.append(n)
        else:
            out.append(run)
            run = [n]
    if run:
        out.append(run)
    return ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0]) for r in out)


def mark_unfinished(bank: ExperienceBank, trial_ids: tuple[str, ...] | list[str]) -> int:
    """End the rows of trials that never ended as interrupted; how many were marked."""
    return bank.mark_interrupted(list(trial_ids), INTERRUPTED) if trial_ids else 0
