"""The four methods of the paper, as switches on one inner loop (all share the same gate).

- ``act``: plan once from the goal and the initial state; no replanning from feedback.
- ``react``: step by step on raw observations; no structured state, no Supervisor.
- ``inner``: the full inner loop (structured state, gate, Supervisor), no experience.
- ``labevolver``: the inner loop plus the outer evolution loop (retrieve, extract, maintain).
- ``adaptive_pd``: the inner loop pouring with gains adapted online, inside the pour, to the
  flow gain it fits to the balance (the pour skill's ``adapt``), no memory. The other methods
  without experience pour with one fixed gain set for every liquid.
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
    #: How it pours: ``fixed`` (one gain set), ``adaptive`` (from this trial's flow), or
    #: ``experience`` (from remembered pours).
    pour: str = "fixed"


METHODS: dict[str, Method] = {
    "act": Method("act", replans=False, structured_state=True, supervisor=False, experience=False, description="one-shot plan from goal + initial state"),
    "react": Method("react", replans=True, structured_state=False, supervisor=False, experience=False, description="step-by-step on raw observations"),
    "inner": Method("inner", replans=True, structured_state=True, supervisor=True, experience=False, description="inner loop: state, gate, Supervisor"),
    "labevolver": Method("labevolver", replans=True, structured_state=True, supervisor=True, experience=True, description="inner loop + experience (outer evolution loop)", pour="experience"),
    "adaptive_pd": Method("adaptive_pd", replans=True, structured_state=True, supervisor=True, experience=False, description="inner loop, pour gains adapted online to the flow measured in the pour", pour="adaptive"),
}


def get_method(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; use one of {', '.join(METHODS)}") from None
