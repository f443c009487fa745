"""Human approval of proposed actions: modes, rules, decisions.

Modes: ``never`` (every gated action is approved by the mode itself), ``always`` (a person
decides every action), ``risky`` (rules decide; the ones that say *ask* go to a person). Rules
are evaluated deny > ask > allow: the strictest matching rule wins, and the decision names it.
What is dispatched is exactly what was approved: the decision carries the action's hash.
"""

from __future__ import annotations

import hashlib
import json
import threading
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, Protocol

MODES = ("always", "risky", "never")
Effect = Literal["deny", "ask", "allow"]
_PRECEDENCE = {"deny": 0, "ask": 1, "allow": 2}


def action_hash(act: dict[str, Any]) -> str:
    """A stable hash of an action (canonical JSON), binding an approval to one exact action."""
    return hashlib.sha256(json.dumps(act, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ApprovalRule:
    """``effect`` applies to actions of type ``action`` (``*`` for any) whose ``arg`` is at most
    ``max_value`` (when given). Created by people in the console ("approve actions like this").

    ``over`` names *ask* rules that this *allow* rule takes precedence over: "approve pours of at
    most 0.5 g" must beat the default "ask before every pour", or it could never take effect
    under deny > ask > allow. A deny is never overridden.
    """

    id: str
    effect: Effect
    action: str = "*"
    arg: str | None = None
    max_value: float | None = None
    note: str = ""
    over: tuple[str, ...] = ()

    def matches(self, act: dict[str, Any]) -> bool:
        if self.action not in ("*", act.get("action")):
            return False
        if self.arg is not None:
            value = act.get("args", {}).get(self.arg)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                return False
            if self.max_value is not None and value > self.max_value:
                return False
        return True

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["over"] = list(self.over)
        return d

    def describe(self) -> str:
        """``allow pour with mass_g <= 0.5`` and the like."""
        text = f"{self.effect} {self.action if self.action != '*' else 'any action'}"
        if self.arg is not None:
            text += f" with {self.arg} <= {self.max_value:g}" if self.max_value is not None else f" with a numeric {self.arg}"
        if self.over:
            text += f" (over {', '.join(self.over)})"
        return text


DEFAULT_RULES: tuple[ApprovalRule, ...] = (
    ApprovalRule("ask-pour", "ask", "pour", note="liquid transfers into the sample are irreversible"),
    ApprovalRule("ask-dispense", "ask", "dispense", note="reagent leaves its bottle"),
    ApprovalRule("allow-rest", "allow", "*", note="motions, measurements and waits are reversible"),
)


@dataclass(frozen=True)
class Decision:
    """approve | veto | edit. ``action`` is what will be dispatched (the edit, for an edit)."""

    kind: Literal["approve", "veto", "edit"]
    by: str  # "human" or "rule:<id>" or "mode:never"
    action: dict[str, Any]
    action_hash: str
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def evaluate_rules(act: dict[str, Any], rules: list[ApprovalRule] | tuple[ApprovalRule, ...]) -> ApprovalRule | None:
    """The strictest rule that matches (deny > ask > allow), or None.

    An allow rule that names ask rules in ``over`` removes those from the contest.
    """
    matching = [r for r in rules if r.matches(act)]
    overridden = {rid for r in matching if r.effect == "allow" for rid in r.over}
    matching = [r for r in matching if not (r.effect == "ask" and r.id in overridden)]
    if not matching:
        return None
    return min(matching, key=lambda r: _PRECEDENCE[r.effect])


class Approver(Protocol):
    def decide(self, act: dict[str, Any], context: dict[str, Any]) -> Decision: ...


@dataclass
class ApprovalPolicy:
    """Mode + rules; asks ``human`` (a callable) when the rules say so."""

    mode: str = "never"
    rules: list[ApprovalRule] = field(default_factory=lambda: list(DEFAULT_RULES))

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown approval mode {self.mode!r}; use one of {', '.join(MODES)}")

    def route(self, act: dict[str, Any]) -> tuple[str, str]:
        """-> (effect, decided_by) before any person is asked.

        A deny rule wins in every mode (``never`` means no person is asked, not that nothing
        is refused); then ``never`` allows, ``always`` asks, and ``risky`` follows the rules.
        """
        rule = evaluate_rules(act, self.rules)
        if rule is not None and rule.effect == "deny":
            return "deny", f"rule:{rule.id}"
        if self.mode == "never":
            return "allow", "mode:never"
        if self.mode == "always":
            return "ask", "mode:always"
        if rule is None:
            return "ask", "no rule matched"
        return rule.effect, f"rule:{rule.id}"


class AutoApprover:
    """Headless: approve what the policy allows; refuse (veto) what would need a person."""

    def __init__(self, policy: ApprovalPolicy | None = None):
        self.policy = policy or ApprovalPolicy("never")

    def decide(self, act: dict[str, Any], context: dict[str, Any]) -> Decision:
        effect, by = self.policy.route(act)
        if effect == "allow":
            return Decision("approve", by, act, action_hash(act))
        reason = "denied by rule" if effect == "deny" else "needs a person, and this run is headless"
        return Decision("veto", by, act, action_hash(act), reason)


class InteractiveApprover:
    """The console's approver: blocks the trial's worker thread until a person decides.

    The UI calls :meth:`resolve` from its own thread. ``pending`` holds what awaits a decision.
    """

    def __init__(self, policy: ApprovalPolicy | None = None):
        self.policy = policy or ApprovalPolicy("risky")
        self._lock = threading.Lock()
        self._event = threading.Event()
        self._decision: Decision | None = None
        self.pending: dict[str, Any] | None = None
        self.on_request: Any = None  # callable(act, context), set by the console
        self.cancelled = False

    def decide(self, act: dict[str, Any], context: dict[str, Any]) -> Decision:
        effect, by = self.policy.route(act)
        if effect == "allow":
            return Decision("approve", by, act, action_hash(act))
        if effect == "deny":
            return Decision("veto", by, act, action_hash(act), "denied by rule")
        with self._lock:
            self.pending, self._decision = act, None
            self._event.clear()
        if self.on_request is not None:
            self.on_request(act, {**context, "routed_by": by})
        while not self._event.wait(0.1):
            if self.cancelled:
                return Decision("veto", "human", act, action_hash(act), "console closed")
        with self._lock:
            decision, self.pending = self._decision, None
        assert decision is not None
        return decision

    def resolve(self, kind: str, action: dict[str, Any] | None = None, reason: str = "") -> None:
        with self._lock:
            if self.pending is None:
                return
            act = action if action is not None else self.pending
            self._decision = Decision(kind, "human", act, action_hash(act), reason)  # type: ignore[arg-type]
            self._event.set()
