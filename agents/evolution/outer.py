"""The outer evolution loop, after each trial: Strategist.extract, then the bank's maintain.

The trial runner calls ``OuterLoop.after_trial`` with the finished trajectory. The Strategist
and the bank come in through the constructor: which extractor runs (deterministic, LLM, a
wrapper that keeps what it extracted) is the caller's choice, not a module global.
"""

from __future__ import annotations

from typing import Any, Protocol

from agents.evolution.strategist import Strategist
from agents.goals import Goal
from agents.loop.trajectory import Trajectory


class ExperienceBank(Protocol):
    """What the outer loop needs of ``memory.ExperienceBank`` (or its remote proxy)."""

    def maintain(self, new: list[Any], used: list[str], success: bool, trial_id: str) -> list[Any]: ...


class OuterLoop:
    """extract -> maintain: the trial's experience merged into the bank (ADD, UPDATE, UPVOTE,
    DOWNVOTE), the experience it used reinforced or weakened by how it went, forgetting."""

    def __init__(self, strategist: Strategist, bank: ExperienceBank):
        self.strategist, self.bank = strategist, bank

    def after_trial(self, trajectory: Trajectory, goal: Goal, lab_id: str) -> list[Any]:
        """Extract experience from ``trajectory`` and maintain the bank; returns the changes."""
        new = self.strategist.extract(trajectory, goal, lab_id)
        return self.bank.maintain(new, trajectory.used_experience(), trajectory.success, trajectory.trial_id)
