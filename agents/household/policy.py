"""The household Operator's surface: what the episode asks of a policy, and the offline one.

A policy is told the goal, the search advice and the retrieved experience once per episode
(``begin``), proposes one command per step from the agent's notes and the Supervisor's last
checkpoint (``propose``), and hears of every gate block (``blocked``). The offline player
(``PlannerPolicy``) and the LLM Operator (``agents.household.llm``) sit side by side behind it.
"""

from __future__ import annotations

from typing import Any, Protocol

from agents.household.goal import HouseholdGoal
from agents.household.methods import HouseholdMethod
from agents.household.player import HouseholdPlayer, Proposal, SearchAdvice
from agents.household.state import TextState
from agents.loop.outcomes import Blocked


class HouseholdPolicy(Protocol):
    name: str

    def begin(self, goal: HouseholdGoal, advice: SearchAdvice, context: list[str], method: HouseholdMethod) -> None: ...

    def propose(self, state: TextState, checkpoint: dict[str, Any] | None) -> Proposal: ...

    def blocked(self, outcome: Blocked) -> None:
        """The gate refused ``outcome.action["command"]`` (``outcome.block``: code, message, remedy)."""
        ...


class PlannerPolicy:
    """The offline player behind the policy protocol."""

    name = "planner"

    def __init__(self) -> None:
        self._player: HouseholdPlayer | None = None
        self._last_block: str | None = None

    def begin(self, goal: HouseholdGoal, advice: SearchAdvice, context: list[str], method: HouseholdMethod) -> None:
        self._player = HouseholdPlayer(goal, advice)

    def propose(self, state: TextState, checkpoint: dict[str, Any] | None) -> Proposal:
        assert self._player is not None, "begin() first"
        p = self._player.propose(state)
        if self._last_block == p.command:  # do not insist on what was just refused
            p = Proposal("the gate refused that; look around", "look")
        self._last_block = None
        return p

    def blocked(self, outcome: Blocked) -> None:
        self._last_block = outcome.action["command"]
