"""Maintenance rules: how a new experience and a trial's outcome change the bank.

Pure decisions over records; `bank.ExperienceBank.maintain` applies them in one transaction.

For each new experience, the existing records of the same kind and task whose condition
matches (no differing string feature such as reagent or lab_id, and every shared numeric
feature within the kernel similarity `MATCH_STATE`: for initial pH, about 0.33 pH apart) are compared by payload (`similarity.payload_agreement`):

- ``same``        -> UPVOTE the best match (nothing new to store), or UPDATE it when the new
                     record's informational (``_...``) values differ: they take the newest;
- ``similar``     -> UPDATE the best match: numeric payload and condition values become running
                     means weighted by how many observations were merged;
- ``contradicts`` -> DOWNVOTE that record (the lab may have changed: a new reagent bottle);
- no agreeing match -> ADD the new record.

Payloads without shared scalar keys fall back to text: cosine >= `SAME_TEXT` counts as same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .embedding import embed
from .records import Experience
from .retrieval import query_text
from .similarity import categorical_conflict, is_numeric, payload_agreement, weakest_feature_similarity

#: Score of a newly added record.
INITIAL_SCORE = 1.0
#: Score change when a record is confirmed by new experience or used in a successful trial.
UPVOTE_DELTA = 0.5
#: UPDATE is a confirmation too, so it reinforces like an upvote.
UPDATE_DELTA = 0.5
#: Score change when contradicted or used in a failed trial.
DOWNVOTE_DELTA = -0.5
#: Score change per unit of human vote (`feedback(vote=-1)` -> -0.5).
FEEDBACK_STEP = 0.5
#: Highest score a record can reach. Retrieval squashes the score (s / (1 + s)), so beyond a few
#: confirmations more adds nothing there; uncapped, a record confirmed in 300 trials would need
#: 300 contradicting ones to lose to fresh evidence after the lab changed (a new bottle), and
#: as many unused trials to be forgotten. Reinforcements (forgetting strength) are not capped.
MAX_SCORE = 5.0


def raised(score: float, delta: float) -> float:
    """The part of a positive ``delta`` that fits under `MAX_SCORE` (never negative)."""
    return max(0.0, min(delta, MAX_SCORE - score))
#: Per-feature kernel similarity every shared feature must reach for two conditions to describe
#: the same situation (exp(-z^2/2) >= 0.8 means within 0.67 kernel scales).
MATCH_STATE = 0.8
#: Text cosine at or above which two payload-less records say the same thing.
SAME_TEXT = 0.9
#: Most records the bank keeps; after forgetting, the lowest scores beyond this are deleted.
DEFAULT_MAX_RECORDS = 5000


@dataclass
class Plan:
    """What to do with one new experience."""

    add: Experience | None = None
    upvote: str | None = None
    update: tuple[str, Experience] | None = None  # (id, merged record)
    downvote: list[str] = field(default_factory=list)
    reason: str = ""


def matches(new: Experience, candidates: list[Experience]) -> list[tuple[float, Experience]]:
    """Candidates describing the same situation as `new`, best state similarity first."""
    out = []
    for old in candidates:
        if old.kind != new.kind or old.task != new.task:
            continue
        if categorical_conflict(new.condition, old.condition):
            continue
        sim = weakest_feature_similarity(new.condition, old.condition)
        if sim >= MATCH_STATE:
            out.append((sim, old))
    out.sort(key=lambda pair: (-pair[0], pair[1].id))
    return out


def agreement(new: Experience, old: Experience) -> str:
    """Payload agreement, with a text fallback when payloads share no scalar keys."""
    verdict = payload_agreement(new.payload, old.payload)
    if verdict != "unrelated":
        return verdict
    cos = float(np.dot(embed(query_text(new.goal_text, new.text)), embed(query_text(old.goal_text, old.text))))
    return "same" if cos >= SAME_TEXT else "unrelated"


def plan(new: Experience, candidates: list[Experience]) -> Plan:
    """Decide ADD / UPDATE / UPVOTE / DOWNVOTE for `new` against existing `candidates`."""
    result = Plan()
    agreeing: tuple[str, Experience] | None = None
    for _, old in matches(new, candidates):
        verdict = agreement(new, old)
        if verdict == "contradicts":
            result.downvote.append(old.id)
        elif verdict in ("same", "similar") and agreeing is None:
            agreeing = (verdict, old)
    if agreeing is None:
        result.add = new
        result.reason = "new experience" if not result.downvote else "contradicts " + ", ".join(result.downvote)
    elif agreeing[0] == "same" and not _news(agreeing[1].payload, new.payload):
        result.upvote = agreeing[1].id
        result.reason = f"confirmed by trial {new.trial_id}"
    else:
        # "similar", or the same finding with a newer observation in its informational keys
        # (the latest first pour's loss, counts so far): an UPDATE confirms like an upvote and
        # also carries the newest informational values over; an upvote alone kept the first
        # trial's values for ever.
        result.update = (agreeing[1].id, merge(agreeing[1], new))
        result.reason = (f"confirmed by trial {new.trial_id}, with its newer observations" if agreeing[0] == "same"
                         else f"merged observation from trial {new.trial_id}")
    return result


def _news(old: Mapping[str, Any], new: Mapping[str, Any]) -> bool:
    """Whether ``new`` holds an informational (``_...``) value that ``old`` does not."""
    return any(str(k).startswith("_") and (k not in old or old[k] != v) for k, v in new.items())


def merge(old: Experience, new: Experience) -> Experience:
    """Merge `new` into `old`: running means of numbers, newest text, old provenance."""
    m = old.merges
    return Experience(
        id=old.id,
        kind=old.kind,
        task=old.task,
        condition=_merge_values(old.condition, new.condition, m),
        payload=_merge_payload(old.payload, new.payload, m),
        text=new.text or old.text,
        goal_text=new.goal_text or old.goal_text,
        trial_id=old.trial_id,
        step_first=old.step_first,
        step_last=old.step_last,
        score=old.score,
        reinforcements=old.reinforcements,
        merges=m + 1,
        uses=old.uses,
        successes=old.successes,
        failures=old.failures,
        created_tick=old.created_tick,
        last_useful_tick=old.last_useful_tick,
    )


def _merge_payload(old: Mapping[str, Any], new: Mapping[str, Any], m: int) -> dict[str, Any]:
    """Running means of what the payload says; informational keys (``_...``) take the newest
    value: they describe the latest observation (its error, when it was noted), not an estimate."""
    out = _merge_values({k: v for k, v in old.items() if not str(k).startswith("_")},
                        {k: v for k, v in new.items() if not str(k).startswith("_")}, m)
    for key, value in old.items():
        if str(key).startswith("_"):
            out[key] = value
    for key, value in new.items():
        if str(key).startswith("_"):
            out[key] = value
    return {k: out[k] for k in [*old, *(k for k in new if k not in old)]}


def _merge_values(old: Mapping[str, Any], new: Mapping[str, Any], m: int) -> dict[str, Any]:
    out: dict[str, Any] = dict(old)
    for key, nv in new.items():
        ov = old.get(key)
        out[key] = _merge_one(ov, nv, m)
    return out


def _merge_one(ov: Any, nv: Any, m: int) -> Any:
    # Running mean: the old value already averages m observations.
    if is_numeric(ov) and is_numeric(nv):
        return (float(ov) * m + float(nv)) / (m + 1)
    if isinstance(ov, dict) and isinstance(nv, dict):
        return _merge_values(ov, nv, m)
    if (
        isinstance(ov, list)
        and isinstance(nv, list)
        and len(ov) == len(nv)
        and all(is_numeric(a) and is_numeric(b) for a, b in zip(ov, nv))
    ):
        return [(float(a) * m + float(b)) / (m + 1) for a, b in zip(ov, nv)]
    return nv
