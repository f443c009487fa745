"""Pouring: a target mass of a liquid into the beaker on the balance, with PD gains.

``PourSteps`` is the planner's part for the pour task (a mixin of ``PlannerPolicy``).
"""

from __future__ import annotations

from typing import Any

from agents.policies.operator import OperatorContext, Proposal
from agents.policies.planner.react import raw_balance, raw_holding
from agents.skills.labskill import action

MAX_POURS = 4
POUR_SETTLE_S = 3.0
# Default pour gains per liquid: kp rad/s per g, kd rad/s per g/s, early stop as a share of
# the mass. Conservative on purpose: on this bench kp 0.02 lands 20 g within 0.05 g for water,
# sucrose and oil in ~25 s, while kp 0.03 already overshoots by 0.6-5 g. Faster gains are what
# experience can earn.
POUR_GAINS: dict[str, dict[str, float]] = {
    "water": {"kp": 0.02, "kd": 0.05, "pre_stop_frac": 0.0},
    "sucrose_50": {"kp": 0.02, "kd": 0.05, "pre_stop_frac": 0.0},
    "olive_oil": {"kp": 0.02, "kd": 0.05, "pre_stop_frac": 0.0},
}


def pour_vessels(inventory: dict[str, dict[str, Any]]) -> tuple[str | None, str | None]:
    """(source vessel, receiving beaker) of a pour: the one holding a liquid, the one on the balance."""
    src = next((k for k, v in inventory.items() if v.get("kind") == "beaker" and v.get("liquid")), None)
    dst = next((k for k, v in inventory.items() if v.get("kind") == "beaker" and v.get("location") == "balance" and k != src), None)
    return src, dst


class PourSteps:
    """The planner's pour task; mixed into ``PlannerPolicy``."""

    def _pour(self, ctx: OperatorContext) -> Proposal:
        """Pour a target mass of a liquid into the beaker on the balance.

        Grasp the source vessel, pour with the PD gains (``kp``, ``kd``) and an early stop
        (``pre_stop_g``: what is still in flight and on the lip when the wrist turns back),
        put the source down, let the balance settle, read it. Under the target: pour the rest
        (a top-up); within the tolerance, or over it (nothing takes liquid back): report.
        """
        goal = self.goal
        target = goal.target_mass_g or 0.0
        src, dst = pour_vessels(ctx.inventory)
        if src is None or dst is None:
            return self._proposal("no source or no receiving beaker", action("finish", report="pour task: the inventory has no source vessel and no beaker on the balance"), ctx, {})
        got = ctx.state.O.balance_g if self.method.structured_state else raw_balance(ctx.history)
        pours = [h for h in ctx.history if h.get("ok") and h["action"].get("action") == "pour"]
        if got is None:
            self.queue.append(("read the balance", action("observe")))
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"why": "no balance reading"})
        remaining = target - got
        if abs(remaining) <= goal.mass_tolerance_g * 0.75 or remaining < 0 or len(pours) >= MAX_POURS:
            report = f"{got:.2f} g of {goal.liquid or 'liquid'} in {dst} after {len(pours)} pours (target {target:.2f} g)"
            return self._proposal("report the result", action("finish", report=report), ctx, {"balance_g": got, "pours": len(pours)})
        gains, why = self._pour_gains(ctx, remaining, first=not pours)
        held = ctx.state.A.holding if self.method.structured_state else raw_holding(ctx.history)
        if held is not None and held != src:
            self.queue.append((f"put {held} back first", action("place", location="home")))
        if held != src:
            self.queue.append((f"take the {goal.liquid or 'liquid'} source", action("grasp", object=src)))
        self.queue.append((f"pour {remaining:.2f} g into {dst}", action("pour", target=dst, mass_g=round(remaining, 3), **gains)))
        self.queue.append(("put the source back", action("place", location="home")))
        self.queue.append(("let the balance settle", action("wait", duration_s=POUR_SETTLE_S)))
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, {"balance_g": got, "remaining_g": remaining, **why})

    def _pour_gains(self, ctx: OperatorContext, remaining_g: float, first: bool) -> tuple[dict[str, float], dict[str, Any]]:
        """PD gains and early stop for the next pour.

        Default: gentle gains and an early stop of a few per cent of the mass (a top-up costs
        10 s of lab time; an overshoot cannot be undone). With experience (labevolver), the
        gains of the best remembered pour of this liquid, its early stop moved by the error it
        ended with. A top-up is small: slower, no early stop beyond a film.
        """
        liquid = self.goal.liquid or "water"
        base = dict(POUR_GAINS.get(liquid, POUR_GAINS["water"]))
        gains = {"kp": base["kp"], "kd": base["kd"], "pre_stop_g": round(min(base["pre_stop_frac"] * remaining_g, remaining_g / 2), 3)}
        why: dict[str, Any] = {"gains": "default for " + liquid}
        if self.method.experience and first:
            best = self._best_remembered_pour(ctx, liquid)
            if best is not None:
                exp, err = best
                g = exp.payload["gains"]
                gains = {"kp": float(g.get("kp", gains["kp"])), "kd": float(g.get("kd", gains["kd"])), "pre_stop_g": round(max(0.0, float(g.get("pre_stop_g", 0.0)) + err), 3)}
                why = {"gains": f"from experience {exp.id} (ended {err:+.2f} g)"}
                self.used.append(exp.id)
        if not first:
            gains["kp"], gains["pre_stop_g"] = round(gains["kp"] * 0.5, 3), round(min(gains["pre_stop_g"], 0.1 * remaining_g), 3)
        gains = {k: round(min(max(v, 0.0), 50.0), 3) for k, v in gains.items()}
        gains["pre_stop_g"] = min(gains["pre_stop_g"], round(remaining_g * 0.9, 3))
        return gains, why

    @staticmethod
    def _best_remembered_pour(ctx: OperatorContext, liquid: str) -> tuple[Any, float] | None:
        """The remembered pour of this liquid that ended closest to its target, and its error (g)."""
        best = None
        for exp in ctx.experience:
            pay, cond = exp.payload, exp.condition
            if exp.kind != "skill" or not isinstance(pay.get("gains"), dict) or cond.get("liquid") not in (None, liquid):
                continue
            err = float(pay.get("_error_g", 0.0))
            if best is None or abs(err) < abs(best[1]):
                best = (exp, err)
        return best
