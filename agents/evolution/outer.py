"""The outer evolution loop, after each trial: Strategist.extract, then the bank's maintain.

``OuterLoop`` is an ``agents.loop.after.AfterTrial``: whoever builds a trial hands it in (the
trial loop never builds it). The Strategist and the bank come in through the constructor: which
extractor runs (deterministic, LLM, the household's) is the caller's choice, not a module global.
"""

from __future__ import annotations

from typing import Any, Protocol

from agents.loop.after import Learned


class Extractor(Protocol):
    """What the outer loop needs of a Strategist."""

    def extract(self, trajectory: Any, goal: Any, lab_id: str) -> list[Any]: ...


class ExperienceBank(Protocol):
    """What the outer loop needs of ``memory.ExperienceBank`` (or its remote proxy)."""

    def maintain(self, new: list[Any], used: list[str], success: bool, trial_id: str) -> list[Any]: ...


class Trajectory(Protocol):
    """What the outer loop reads of a finished trajectory (the lab's or the household's)."""

    trial_id: str
    success: bool

    def used_experience(self) -> list[str]: ...


class OuterLoop:
    """extract -> maintain: the trial's experience merged into the bank (ADD, UPDATE, UPVOTE,
    DOWNVOTE), the experience it used reinforced or weakened by how it went, forgetting."""

    def __init__(self, strategist: Extractor, bank: ExperienceBank):
        self.strategist, self.bank = strategist, bank

    def bind_events(self, emit: Any) -> None:
        """A Strategist that asks a model puts its request on the trial's stream (an ``llm`` event)."""
        bind = getattr(self.strategist, "bind_events", None)
        if bind is not None:
            bind(emit)

    def after_trial(self, trajectory: Trajectory, goal: Any, lab_id: str) -> Learned:
        """Extract experience from ``trajectory`` and maintain the bank."""
        new = self.strategist.extract(trajectory, goal, lab_id)
        changes = self.bank.maintain(new, trajectory.used_experience(), trajectory.success, trajectory.trial_id)
        return Learned(list(new), list(changes))
