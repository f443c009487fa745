"""What runs after a trial: the caller's choice, handed to the trial loop as an ``AfterTrial``.

The inner loop does not know the outer one. LabEvolver's caller hands it
``agents.evolution.outer.OuterLoop`` (Strategist.extract, then the bank's maintain); a method
without experience gets nothing; a household stream hands its own. Whatever it is, it returns
what it learned, and that goes into the trial's result (``TrialResult.learned``), so no harness
has to wrap the Strategist to find out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol


@dataclass(frozen=True)
class Learned:
    """What the outer loop took from one trial."""

    #: The experience the Strategist extracted (``memory.Experience`` records).
    experience: list[Any] = field(default_factory=list)
    #: What the bank did with it and with the experience the trial used
    #: (``memory.MemoryChange`` records: ADD, UPDATE, UPVOTE, DOWNVOTE, DECAY, DELETE).
    changes: list[Any] = field(default_factory=list)


NOTHING_LEARNED = Learned()


class AfterTrial(Protocol):
    """Runs once a trial has ended, with its trajectory; one method."""

    def after_trial(self, trajectory: Any, goal: Any, lab_id: str) -> Learned:
        """Learn from ``trajectory`` (the trial toward ``goal`` in lab ``lab_id``)."""
        ...
