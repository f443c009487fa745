"""The Operator's contract: context in, proposal out. Policies implement ``Policy``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from agents.goals import Goal
from agents.skills.labskill import SkillSpec
from agents.state import LabState


@dataclass(frozen=True)
class RetrievedExperience:
    """An experience record as retrieval handed it to the Operator.

    Two different scores: ``retrieval_score`` is how well the record matched this query (goal
    and state), ``record_score`` is the bank's own score of the record (reinforcements minus
    decay and contradictions). Policies weigh evidence by ``record_score``.
    """

    id: str
    kind: str  # skill | strategy | safety
    text: str
    payload: dict[str, Any]
    condition: dict[str, Any]
    retrieval_score: float
    record_score: float

    def to_event(self) -> dict[str, Any]:
        """The record as the ``retrieval`` event carries it (``score`` is the retrieval score)."""
        return {"id": self.id, "kind": self.kind, "score": self.retrieval_score, "record_score": self.record_score, "text": self.text,
                "payload": self.payload, "condition": self.condition}


@dataclass
class OperatorContext:
    """c_t = (g, s_t, I_LS) plus retrieved experience, the last checkpoint and gate exception."""

    goal: Goal
    state: LabState
    inventory: dict[str, dict[str, Any]]
    skills: list[SkillSpec]
    experience: list[RetrievedExperience] = field(default_factory=list)
    checkpoint: dict[str, Any] | None = None
    last_exception: dict[str, Any] | None = None
    history: list[dict[str, Any]] = field(default_factory=list)  # raw (action, result) pairs
    step: int = 0
    structured_state: bool = True
    #: The robot's limits the gate checks against (reach, balance capacity): the agent's own robot.
    limits: dict[str, Any] = field(default_factory=dict)
    #: Which lab the agent works in (its own records of this lab are its own).
    lab_id: str = ""


@dataclass
class Proposal:
    """u_t (intent) and a_t (action), with the policy's raw output for the console."""

    intent: str
    action: dict[str, Any]
    raw: str = ""
    used_experience: list[str] = field(default_factory=list)
    #: The way round a block this action is a step of: ``{"for": rule code, "name": recovery}``
    #: (None for the plan's own steps); the Strategist reads it off the trajectory.
    recovery: dict[str, str] | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {"intent": self.intent, "action": self.action, "raw": self.raw, "used_experience": list(self.used_experience)}
        if self.recovery is not None:
            d["recovery"] = dict(self.recovery)
        return d


class Policy(Protocol):
    name: str

    def reset(self, goal: Goal, method: Any) -> None: ...

    def propose(self, ctx: OperatorContext) -> Proposal: ...
