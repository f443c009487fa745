"""The methods of the ALFWorld comparison, as the episode loop reads them.

- act: acts from the latest observation only (no notes of what it passed, no thoughts in the
  LLM prompt), no experience;
- react: step-by-step from its notes (the LLM prompt asks for a thought before each action),
  no experience, no Supervisor;
- memp: react plus MemP's memory: every trajectory stored as one workflow, retrieved by
  similarity, never merged or forgotten;
- labevolver: react plus the Supervisor and the outer loop (Strategist, maintenance with
  forgetting, state-paired retrieval);
- labevolver_no_forgetting: the same with the bank's decay switched off.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HouseholdMethod:
    name: str
    memory: str  # "none" | "memp" | "labevolver"
    notes: bool = True  # remember what was seen on receptacles passed
    thoughts: bool = True  # LLM prompt asks for a thought before the action
    supervisor: bool = False
    forgetting: bool = True

    @property
    def learns(self) -> bool:
        return self.memory != "none"


METHODS = {
    "act": HouseholdMethod("act", "none", notes=False, thoughts=False),
    "react": HouseholdMethod("react", "none"),
    "memp": HouseholdMethod("memp", "memp", forgetting=False),
    "labevolver": HouseholdMethod("labevolver", "labevolver", supervisor=True),
    "labevolver_no_forgetting": HouseholdMethod("labevolver_no_forgetting", "labevolver", supervisor=True, forgetting=False),
}


def get_household_method(name: str) -> HouseholdMethod:
    try:
        return METHODS[name.replace("-", "_")]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}") from None
