"""The safety gate Gamma(s_t, a_t) = interface AND procedural AND physical, checked before dispatch.

Each layer is a module of named rules (``interface``, ``procedural``, ``physical``; the
``proc.not_atomic`` rule sits with the dry run it uses). The first block wins, in layer order:
there is no point reasoning about the physics of a malformed call. The gate reasons only on the
agent's state s_t, the lab's inventory sheet and the robot's limits, never on the simulator.
"""

from __future__ import annotations

from typing import Any

from agents.safety import interface, physical, placement, procedural  # noqa: F401  (register the rules)
from agents.safety import dryrun  # noqa: F401  (registers proc.not_atomic)
from agents.safety import bench_rules  # noqa: F401  (weighing, spare bottles, the lab assistant, transfers)
from agents.safety.physical import MIN_CONFIDENCE
from agents.safety.rules import ALLOW, LAYERS, RULES, GateContext, GateVerdict, RuleSpec, block, run_rules

__all__ = ["ALLOW", "LAYERS", "MIN_CONFIDENCE", "RULES", "GateContext", "GateVerdict", "RuleSpec", "block", "check", "rules_table"]


def check(act: Any, ctx: GateContext, layers: tuple[str, ...] = LAYERS) -> GateVerdict:
    """Run every rule, layer by layer; return the first block or ALLOW.

    ``layers`` restricts the check (the LLM policy runs the interface layer on a reply before
    proposing it, so a model can fix a typo without spending a trial step). Never raises: a
    rule that fails on an input nobody foresaw blocks it instead (``intf.malformed``).
    """
    return run_rules(act, ctx, layers)


def rules_table() -> list[dict[str, str]]:
    """Every rule in layer order, for docs, the console and ``labconsole validate``."""
    ordered = sorted(RULES, key=lambda r: LAYERS.index(r.layer))
    return [{"layer": r.layer, "code": r.code, "description": r.description} for r in ordered]
