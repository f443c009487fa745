"""What runs after a household episode: an ``agents.loop.after.AfterTrial``, built by the caller.

- labevolver: the outer evolution loop itself (``agents.evolution.outer.OuterLoop``) with the
  household Strategist, ``HouseholdStrategist`` (the skill, strategy and safety experience of an
  episode, ``experience.extract``), then the bank's maintain;
- memp: ``WorkflowStore``, MemP's memory: every trajectory stored whole as one workflow record,
  never merged or forgotten;
- a method without memory: nothing (``outer_loop`` gives None).
"""

from __future__ import annotations

from typing import Any, Protocol

from agents.evolution.outer import OuterLoop
from agents.household import experience as xp
from agents.household.goal import HouseholdGoal
from agents.household.methods import HouseholdMethod
from agents.loop.after import AfterTrial, Learned


class HouseholdBank(Protocol):
    """What the household's outer loops need of ``memory.ExperienceBank``."""

    def retrieve(self, task: str, goal_text: str, features: dict[str, Any], **kw: Any) -> list[Any]: ...

    def maintain(self, new: list[Any], used: list[str], success: bool, trial_id: str) -> list[Any]: ...

    def add_many(self, records: list[Any], reason: str = ...) -> int: ...


def strategy_payloads(bank: HouseholdBank) -> dict[str, dict[str, Any]]:
    """The payloads of the bank's strategy records now, by object type (the Strategist adds an
    episode's counts to them). Read through the retrieval index (`bank.sql` would snapshot the
    whole bank to a file first)."""
    hits = bank.retrieve(xp.TASK, "find an object", {}, k=100_000, kinds=["strategy"], log=False)
    out: dict[str, dict[str, Any]] = {}
    for h in sorted(hits, key=lambda h: h.experience.id):
        payload = h.experience.payload
        if payload.get("object") and "_looked" in payload:
            out.setdefault(payload["object"], dict(payload))
    return out


class HouseholdStrategist:
    """Strategist.extract for text episodes. It reads the bank's strategy records as they stand
    when the episode ends, because an episode's looks are added to their counts."""

    def __init__(self, bank: HouseholdBank):
        self.bank = bank

    def extract(self, episode: xp.Episode, goal: HouseholdGoal, lab_id: str) -> list[Any]:
        return xp.extract(episode, strategy_payloads(self.bank))


class WorkflowStore:
    """MemP's outer loop: the episode's whole trajectory goes into the bank as one workflow."""

    def __init__(self, bank: HouseholdBank):
        self.bank = bank

    def after_trial(self, trajectory: xp.Episode, goal: HouseholdGoal, lab_id: str) -> Learned:
        workflow = xp.memp_workflow(trajectory)
        self.bank.add_many([workflow], reason=f"memp workflow of {trajectory.trial_id}")
        # Stored as it is, without maintenance: nothing in the bank changed but the addition.
        return Learned([workflow], [])


def outer_loop(method: HouseholdMethod, bank: HouseholdBank) -> AfterTrial | None:
    """What runs after each episode of ``method`` that learns into ``bank``."""
    if method.memory == "labevolver":
        return OuterLoop(HouseholdStrategist(bank), bank)
    if method.memory == "memp":
        return WorkflowStore(bank)
    return None
