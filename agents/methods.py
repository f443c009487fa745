"""The four methods of the paper, as switches on one inner loop (all share the same gate).

- ``act``: plan once from the goal and the initial state; no replanning from feedback.
- ``react``: step by step on raw observations; no structured state, no Supervisor.
- ``inner``: the full inner loop (structured state, gate, Supervisor), no experience.
- ``labevolver``: the inner loop plus the outer evolution loop (retrieve, extract, maintain).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    name: str
    replans: bool
    structured_state: bool
    supervisor: bool
    experience: bool
    description: str


METHODS: dict[str, Method] = {
    "act": Method("act", replans=False, structured_state=True, supervisor=False, experience=False, description="one-shot plan from goal + initial state"),
    "react": Method("react", replans=True, structured_state=False, supervisor=False, experience=False, description="step-by-step on raw observations"),
    "inner": Method("inner", replans=True, structured_state=True, supervisor=True, experience=False, description="inner loop: state, gate, Supervisor"),
    "labevolver": Method("labevolver", replans=True, structured_state=True, supervisor=True, experience=True, description="inner loop + experience (outer evolution loop)"),
}


def get_method(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; use one of {', '.join(METHODS)}") from None
