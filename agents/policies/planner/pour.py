"""Pouring: a target mass of a liquid into the beaker on the balance, with PD gains.

``PourSteps`` is the planner's part for the pour task (a mixin of ``PlannerPolicy``).
"""

from __future__ import annotations

from typing import Any

from agents.policies.operator import OperatorContext, Proposal, RetrievedExperience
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


#: Experience (labevolver): the approach tilt stays this far below the lowest tilt at which the
#: balance saw this liquid arrive, rad (the balance sees the onset late, never early).
APPROACH_MARGIN_RAD = 0.15
#: A remembered pour within this of its target is good enough to build a faster one on, g.
GOOD_POUR_G = 0.05
#: One exploration step from the fastest good pour: kp times KP_STEP, the PD's time constant
#: kd / kp times TAU_STEP (a faster approach to the target with a gentler push at the onset).
KP_STEP = 0.85
TAU_STEP = 0.8
#: Adaptive PD's first pour: this share of the mass, with the default gains.
ADAPTIVE_PROBE_SHARE = 0.5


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
        amount = remaining
        if self.method.pour == "adaptive" and not pours:
            # Adaptive PD: half the mass with the default gains measures the flow (onset,
            # error), and the rest is poured with gains adapted to it.
            amount = remaining * ADAPTIVE_PROBE_SHARE
        gains, why = self._pour_gains(ctx, amount, first=not pours)
        remaining = amount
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
            learned = self._learned_pour(ctx, liquid, gains)
            if learned is not None:
                gains, why = learned
        if self.method.pour == "adaptive" and not first:
            measured = self._measured_pour(ctx, liquid)
            learned = self._learned_pour(ctx, liquid, gains, measured) if measured else None
            if learned is not None:
                gains, why = learned
                return self._bounded(gains, remaining_g), {**why, "adapted": "from this trial's first pour"}
        if not first:
            gains["kp"], gains["pre_stop_g"] = round(gains["kp"] * 0.5, 3), round(min(gains["pre_stop_g"], 0.1 * remaining_g), 3)
        return self._bounded(gains, remaining_g), why

    @staticmethod
    def _bounded(gains: dict[str, float], remaining_g: float) -> dict[str, float]:
        gains = {k: round(min(max(v, 0.0), 2.0 if k == "approach_tilt_rad" else 50.0), 4) for k, v in gains.items()}
        gains["pre_stop_g"] = min(gains["pre_stop_g"], round(remaining_g * 0.9, 3))
        return gains

    @staticmethod
    def _measured_pour(ctx: OperatorContext, liquid: str) -> list[RetrievedExperience]:
        """This trial's last pour as a record of the same shape as remembered ones (its gains,
        error, onset, pour time), for adaptive PD."""
        last = next((h for h in reversed(ctx.history) if h.get("ok") and h["action"].get("action") == "pour"), None)
        if last is None:
            return []
        args, fb = last["action"].get("args", {}), last.get("feedback", {})
        if fb.get("delivered_g") is None:
            return []
        payload = {"gains": {k: float(args[k]) for k in ("kp", "kd", "pre_stop_g", "approach_tilt_rad") if k in args},
                   "_error_g": float(fb["delivered_g"]) - float(args.get("mass_g", 0.0))}
        for key, fb_key in (("_pour_s", "pour_s"), ("_onset_tilt_rad", "onset_tilt_rad")):
            if isinstance(fb.get(fb_key), (int, float)):
                payload[key] = float(fb[fb_key])
        return [RetrievedExperience(id="this-trial", kind="skill", text="", payload=payload, condition={"liquid": liquid}, retrieval_score=1.0, record_score=1.0)]

    def _learned_pour(self, ctx: OperatorContext, liquid: str, default: dict[str, float], records: list[RetrievedExperience] | None = None) -> tuple[dict[str, float], dict[str, Any]] | None:
        """Gains, early stop and approach tilt for this liquid from remembered pours, or None.

        Exploit and explore safely: the approach tilt stays ``APPROACH_MARGIN_RAD`` below the
        lowest onset the balance saw; from a pour that ended within half of ``GOOD_POUR_G``, one
        step faster (``KP_STEP``, ``TAU_STEP``); within twice it, the same gains; an overshoot
        beyond that, one step gentler. The early stop moves by the error the pour it builds on
        ended with.
        """
        pours = [e for e in (ctx.experience if records is None else records) if e.kind == "skill" and isinstance(e.payload.get("gains"), dict) and e.condition.get("liquid") in (None, liquid)]
        if not pours:
            return None
        onsets = [float(e.payload["_onset_tilt_rad"]) for e in pours if isinstance(e.payload.get("_onset_tilt_rad"), (int, float))]
        err_of = lambda e: float(e.payload.get("_error_g", 0.0))  # noqa: E731
        tau_of = lambda e: float(e.payload["gains"].get("kd", default["kd"])) / max(float(e.payload["gains"].get("kp", default["kp"])), 1e-6)  # noqa: E731
        # The bank keeps one record per liquid and target (the newest pour): build on the
        # most accurate of those retrieved.
        base = min(pours, key=lambda e: abs(err_of(e)))
        err = err_of(base)
        if abs(err) <= GOOD_POUR_G / 2:
            step, how = (KP_STEP, TAU_STEP), "explore one step faster"
        elif abs(err) <= 2 * GOOD_POUR_G:
            step, how = (1.0, 1.0), "exploit"
        else:
            step, how = ((1.0, 1.0 / TAU_STEP), "one step gentler") if err > 0 else ((1.0, 1.0), "exploit")
        g = base.payload["gains"]
        kp = float(g.get("kp", default["kp"])) * step[0]
        kd = kp * tau_of(base) * step[1]
        pre_stop = max(0.0, float(g.get("pre_stop_g", 0.0)) + err_of(base))
        gains = {"kp": round(kp, 4), "kd": round(kd, 4), "pre_stop_g": round(pre_stop, 3)}
        if onsets:
            gains["approach_tilt_rad"] = round(max(min(onsets) - APPROACH_MARGIN_RAD, 0.0), 3)
        if records is None:
            self.used.append(base.id)
        return gains, {"gains": f"{how} from experience {base.id} (ended {err_of(base):+.3f} g in {base.payload.get('_pour_s', '?')} s)"}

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
