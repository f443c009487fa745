"""What every gate rule is made of: the verdict, the context, the registry, the rule loop.

A rule returns None (pass) or a ``GateVerdict`` that blocks, naming the layer, the rule code,
the offending field, a message and a remedy. The layer modules (``interface``, ``procedural``,
``physical``) register their rules here; ``agents.safety.gate`` composes them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Callable

from agents.state import LabState

LAYERS = ("interface", "procedural", "physical")


@dataclass(frozen=True)
class GateVerdict:
    allowed: bool
    layer: str | None = None
    code: str | None = None
    field: str | None = None
    message: str = ""
    remedy: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


ALLOW = GateVerdict(allowed=True, message="all rules passed")


@dataclass(frozen=True)
class GateContext:
    """What the gate may know: the agent's state, the inventory sheet and the robot's limits.

    ``atomic_only``: the trial loop dispatches atomic actions and digital tools only, so there a
    semantic skill is blocked (with the verdict of the first of its steps that would be blocked);
    a dry run (``labconsole validate``) expands it and gates each step instead.
    """

    state: LabState
    inventory: dict[str, dict[str, Any]]
    limits: dict[str, Any]
    atomic_only: bool = True


Rule = Callable[[dict[str, Any], GateContext], GateVerdict | None]


@dataclass(frozen=True)
class RuleSpec:
    layer: str
    code: str
    description: str
    check: Rule


RULES: list[RuleSpec] = []


def rule(layer: str, code: str, description: str) -> Callable[[Rule], Rule]:
    def register(fn: Rule) -> Rule:
        RULES.append(RuleSpec(layer, code, description, fn))
        return fn

    return register


def block(layer: str, code: str, field: str | None, message: str, remedy: str) -> GateVerdict:
    return GateVerdict(False, layer, code, field, message, remedy)


def run_rules(act: Any, ctx: GateContext, layers: tuple[str, ...] = LAYERS) -> GateVerdict:
    """Every registered rule, layer by layer; the first block, or ALLOW.

    Never raises: a rule that fails on an input nobody foresaw blocks it instead
    (``intf.malformed``), so a gap in a rule is a refusal, never a crash or a pass.
    """
    if not RULES:
        raise RuntimeError("no gate rules registered: import agents.safety.gate")
    try:
        for layer in layers:
            for spec in RULES:
                if spec.layer != layer:
                    continue
                verdict = spec.check(act, ctx)
                if verdict is not None:
                    return verdict
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, RecursionError, OverflowError) as exc:
        return block("interface", "intf.malformed", None, f"the gate could not read this action ({type(exc).__name__})", "emit one JSON object {\"action\": str, \"args\": {...}} that matches the skill's schema")
    return ALLOW
