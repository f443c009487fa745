"""Plain record types of the experience bank.

`memory` imports nothing else of the project, so the Strategist (in `agents`) builds these
records itself and the trial loop turns `MemoryChange` into `memory` events.
"""

from __future__ import annotations

import secrets
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

Kind = Literal["skill", "strategy", "safety"]
KINDS: tuple[str, ...] = ("skill", "strategy", "safety")

#: Operations written to `experience_events.op`.
Op = Literal["ADD", "UPDATE", "UPVOTE", "DOWNVOTE", "DECAY", "DELETE", "ROLLBACK"]
OPS: tuple[str, ...] = ("ADD", "UPDATE", "UPVOTE", "DOWNVOTE", "DECAY", "DELETE", "ROLLBACK")

#: A condition maps feature names to numbers (compared with a Gaussian kernel) or strings
#: (compared exactly), e.g. {"task": "ph", "initial_ph": 6.8, "reagent": "HCl"}.
Condition = dict[str, float | int | str | bool]


class BankError(Exception):
    """The bank file or a request to it is unusable (missing, locked, bad id, bad query).

    Messages say what was wrong and what to do instead.
    """


class UnknownExperience(BankError, KeyError):
    """No experience (or event) with the given id exists in the bank."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else "unknown experience"


_last_us = 0
_id_lock = threading.Lock()


def new_experience_id() -> str:
    """A fresh experience id that sorts in creation order: ``exp-`` + 13 hex digits of a
    monotonic microsecond clock + 4 random ones (unique across processes).

    Matching, retrieval and forgetting break ties between equally scored records by id. With
    random ids the winner of a tie differed from one run of the same seeded stream to the next
    (a 500-trial stream parted at trial 280 or 300); in creation order it is the older record,
    in every run.
    """
    global _last_us
    with _id_lock:
        _last_us = max(time.time_ns() // 1000, _last_us + 1)
        us = _last_us
    return f"exp-{us:013x}{secrets.randbits(16):04x}"


@dataclass(kw_only=True)
class Experience:
    """One reusable piece of experience: a skill parameter set, a strategy or a safety rule.

    `trial_id` + `step_first..step_last` point at the stretch of the trial's recording it came
    from. Bookkeeping fields (`score`, `reinforcements`, ...) are owned by the bank: a new record
    from the Strategist leaves them at their defaults.
    """

    kind: str
    task: str
    condition: Condition
    payload: dict[str, Any]
    text: str
    trial_id: str | None = None
    step_first: int | None = None
    step_last: int | None = None
    #: Goal phrase this experience serves ("bring the beaker to pH 5.0"); embedded with `text`.
    goal_text: str = ""
    id: str = field(default_factory=new_experience_id)
    score: float = 1.0
    #: How many times it was confirmed (UPDATE/UPVOTE); grows the forgetting strength S.
    reinforcements: int = 0
    #: How many observations were merged into the payload (running means weight by this).
    merges: int = 1
    uses: int = 0
    successes: int = 0
    failures: int = 0
    #: Bank trial clock (count of maintained trials) when added / last reinforced.
    created_tick: int = 0
    last_useful_tick: int = 0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Experience.kind must be one of {KINDS}, got {self.kind!r}")
        if not self.task:
            raise ValueError("Experience.task must be a non-empty task name such as 'ph'")

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable copy (event snapshots, `--json` output).

        condition and payload are copied one level deep: enough for the flat dicts records
        carry, and far cheaper than `dataclasses.asdict` when 100k records are snapshotted.
        """
        out = {name: getattr(self, name) for name in _FIELDS}
        out["condition"] = dict(self.condition)
        out["payload"] = dict(self.payload)
        return out

    def copy(self) -> "Experience":
        """An independent copy (nested payload values are shared, as in `to_dict`)."""
        return Experience(**self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Experience":
        """Inverse of `to_dict`; unknown keys are ignored so old snapshots still load."""
        return cls(**{k: v for k, v in data.items() if k in _FIELDS})


_FIELDS: tuple[str, ...] = tuple(Experience.__dataclass_fields__)


@dataclass(frozen=True)
class Retrieved:
    """One retrieval hit: the experience, its total score and the parts it is made of.

    `parts` holds ``goal`` (text cosine), ``state`` (condition similarity in [0, 1]) and
    ``score`` (the record's squashed bank score), each before weighting.
    """

    experience: Experience
    score: float
    parts: dict[str, float]


@dataclass(frozen=True)
class MemoryChange:
    """One change the bank made; the trial loop emits each as a `memory` event."""

    op: str
    experience_id: str
    delta: float
    reason: str
    event_id: int | None = None
    score_after: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
