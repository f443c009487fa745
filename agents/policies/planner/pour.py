"""Pouring: a target mass of a liquid into the beaker on the balance, with PD gains.

``PourSteps`` is the planner's part for the pour task (a mixin of ``PlannerPolicy``).
"""

from __future__ import annotations

from typing import Any

from agents.goals import DEFAULT_LIQUID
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
#: remembered pours saw this liquid begin to flow, rad.
APPROACH_MARGIN_RAD = 0.08
#: One exploration step from the fastest accurate pour: kp times KP_STEP (the wrist crosses the
#: onset more gently, so the surge when the lip wets is smaller) and the PD's time constant
#: kd / kp times TAU_STEP (a faster approach to the target).
KP_STEP = 0.85
TAU_STEP = 0.7
#: The flow the PD asks for at the start of a pour (mass / time constant) stays below this
#: share of the peak flow the balance measured when the liquid surged over the wetted lip:
#: asking for more, the D term no longer brakes the surge and the pour ends inside it.
MAX_FLOW_SHARE = 0.8
#: The flow loop (tilt -> flow, closed by the D term: kd x the flow gain the pour fitted) stays
#: at least this many times faster than the approach to the target (1 / time constant): slower,
#: the D term cannot hold the flow to what the PD asks and the pour overshoots.
MIN_LOOP_SEPARATION = 3.0
#: A pour whose balance dropped by more than this after the stop (overrun below minus this)
#: stopped on a reading the stream's impact inflated: the onset surge was still running, g.
SURGE_OVERRUN_G = -0.3
#: The lip film's drip the balance can tell from its noise (two readings in the dosing filter
#: differ by about 0.014 g sd): below it a short drain hold loses nothing it could see, g.
DRIP_READABLE_G = 0.03
SHORT_DRAIN_S = 0.6
#: Share of a remembered pour's error its early stop moves by.
PRE_STOP_GAIN = 0.5
#: Remembered pours at another target mass count as this one's within this, g.
SAME_TARGET_G = 0.5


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
        if self.method.structured_state and self.method.replans and not pours and ctx.state.O.balance_zeroed is False:
            # The balance does not read zero with the empty beaker on it: nobody tared it, and
            # what it reads is not what a pour would add. Zero it first.
            held = ctx.state.A.holding
            if held is not None:
                self.queue.append((f"recover phys.balance_not_zeroed by tare: put {held} back first", action("place", location="home")))
            self.queue.append((f"recover phys.balance_not_zeroed by tare: the balance reads {got:.2f} g before any pour: zero it", action("tare")))
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"balance_g": got, "why": "not zeroed"})
        remaining = target - got
        if abs(remaining) <= goal.mass_tolerance_g * 0.75 or remaining < 0 or len(pours) >= MAX_POURS:
            report = f"{got:.2f} g of {goal.liquid or 'liquid'} in {dst} after {len(pours)} pour{'' if len(pours) == 1 else 's'} (target {target:.2f} g)"
            return self._proposal("report the result", action("finish", report=report), ctx, {"balance_g": got, "pours": len(pours)})
        if self.method.structured_state:
            if self.method.experience:
                self._veto_limits(ctx)
            remaining = self._capped(dst, remaining)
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

    def _pour_gains(self, ctx: OperatorContext, remaining_g: float, first: bool) -> tuple[dict[str, Any], dict[str, Any]]:
        """PD gains and early stop for the next pour.

        Fixed PD (every method without experience): the one default gain set. Adaptive PD: the
        same start, with the skill adapting the gains online (``adapt``). LabEvolver: gains,
        approach tilt, early stop and drain hold from its remembered pours of this liquid
        (``_learned_pour``). A top-up is small: slower, no early stop beyond a film.
        """
        liquid = self.goal.liquid or DEFAULT_LIQUID
        # A liquid without gains of its own starts from water's.
        base = dict(POUR_GAINS.get(liquid, POUR_GAINS[DEFAULT_LIQUID]))
        gains: dict[str, Any] = {"kp": base["kp"], "kd": base["kd"], "pre_stop_g": round(min(base["pre_stop_frac"] * remaining_g, remaining_g / 2), 3)}
        why: dict[str, Any] = {"gains": "default for " + liquid}
        if self.method.experience and first:
            learned = self._learned_pour(ctx, liquid, gains, remaining_g)
            if learned is not None:
                gains, why = learned
        if not first:
            gains["kp"], gains["pre_stop_g"] = round(gains["kp"] * 0.5, 4), round(min(gains["pre_stop_g"], 0.1 * remaining_g), 3)
        gains = self._bounded(gains, remaining_g)
        if self.method.pour == "adaptive":
            gains["adapt"] = True
            why["adapted"] = "online, from the flow the balance measures in this pour"
        return gains, why

    @staticmethod
    def _bounded(gains: dict[str, Any], remaining_g: float) -> dict[str, Any]:
        gains = {k: round(min(max(v, 0.0), 2.0 if k == "approach_tilt_rad" else 50.0), 4) for k, v in gains.items()}
        gains["pre_stop_g"] = min(gains["pre_stop_g"], round(remaining_g * 0.9, 3))
        return gains

    def _learned_pour(self, ctx: OperatorContext, liquid: str, default: dict[str, Any], mass_g: float) -> tuple[dict[str, Any], dict[str, Any]] | None:
        """Gains, early stop, approach tilt and drain hold for this liquid from remembered pours.

        Exploit and explore safely, on the pours remembered at this target (the Strategist
        labels each ``accurate``, ``near`` or ``missed``); without any, on those at other
        targets, kp scaled down to the larger mass, exploited as they are:

        - the approach tilt stays ``APPROACH_MARGIN_RAD`` below the lowest onset the balance saw;
        - from the fastest accurate pour, one step faster (``KP_STEP``, ``TAU_STEP``), with the
          flow the PD asks for capped at ``MAX_FLOW_SHARE`` of the surge the balance measured,
          unless a remembered pour at least that fast missed: then that accurate pour as it was;
        - with no accurate pour: from the closest one, the same gains after a near miss, else
          one step gentler: a lower kp after an onset surge (the balance fell after the stop),
          a slower time constant after any other miss;
        - the early stop moves by the error the base pour ended with; the drain hold is short
          when the balance saw nothing drip in the base pour's hold.
        """
        tol = self.goal.mass_tolerance_g
        pours = [RememberedPour(e, default, tol) for e in ctx.experience
                 if e.kind == "skill" and isinstance(e.payload.get("gains"), dict) and e.condition.get("liquid") in (None, liquid)]
        if not pours:
            return None
        target = float(self.goal.target_mass_g or mass_g)
        same = [p for p in pours if p.target_g is not None and abs(p.target_g - target) <= SAME_TARGET_G]
        step = next_pour_step(same or pours, bool(same), mass_g)
        gains = step.gains(bool(same), mass_g, pours)
        if step.cite:
            self.used.append(step.base.id)
        base = step.base
        at = "" if same else f" at {base.target_g} g"
        return gains, {"gains": f"{step.how} from experience {base.id}{at} (ended {base.error_g:+.3f} g in {base.payload.get('_pour_s', '?')} s)"}


class RememberedPour:
    """A remembered pour of the liquid: its skill record read with the defaults for what it
    lacks, ``tol`` (g) deciding its outcome where the Strategist did not label one."""

    def __init__(self, record: RetrievedExperience, default: dict[str, Any], tol: float) -> None:
        self.record, self.default, self.tol = record, default, tol
        self.id, self.payload = record.id, record.payload

    def num(self, key: str) -> float | None:
        v = self.payload.get(key)
        return float(v) if isinstance(v, (int, float)) else None

    @property
    def error_g(self) -> float:
        """What the pour ended off its target by, g (0 when it was not recorded)."""
        return self.num("_error_g") or 0.0

    @property
    def outcome(self) -> str:
        o = self.record.condition.get("outcome")
        if o in ("accurate", "near", "missed"):
            return o
        err = abs(self.error_g)
        return "accurate" if err <= self.tol / 4 else "near" if err <= self.tol / 2 else "missed"

    def gain(self, key: str) -> float:
        return float(self.payload["gains"].get(key, self.default.get(key, 0.0)))

    @property
    def tau(self) -> float:
        """The PD's time constant kd / kp, s."""
        return self.gain("kd") / max(self.gain("kp"), 1e-6)

    @property
    def target_g(self) -> float | None:
        t = self.record.condition.get("target_g")
        return float(t) if isinstance(t, (int, float)) else None


class PourStep:
    """The next pour as a step from a remembered one: kp times ``kp_factor``, the time constant
    times ``tau_factor``; ``cite`` when the pour uses the base record's gains as they were."""

    def __init__(self, base: RememberedPour, kp_factor: float, tau_factor: float, how: str, cite: bool) -> None:
        self.base, self.kp_factor, self.tau_factor, self.how, self.cite = base, kp_factor, tau_factor, how, cite

    def gains(self, same: bool, mass_g: float, pours: list[RememberedPour]) -> dict[str, Any]:
        """kp, kd, early stop, approach tilt and drain hold for a pour of ``mass_g``; ``same``:
        the base was poured at this target; ``pours``: every remembered pour of the liquid."""
        base = self.base
        kp = base.gain("kp") * self.kp_factor
        if not same:
            # Learned at another mass: the wrist crosses the onset at kp x mass, so a larger
            # pour gets a proportionally smaller kp (never a larger one).
            kp *= min(1.0, (base.target_g or mass_g) / mass_g)
        kd = kp * base.tau * self.tau_factor
        # The early stop moves by the error of an accurate or near pour at this mass only.
        pre_stop = base.gain("pre_stop_g")
        if same and base.outcome != "missed":
            # Half the error: the balance's noise (0.01 g) is in every error, and correcting
            # all of it every time rings.
            pre_stop = max(0.0, pre_stop + PRE_STOP_GAIN * base.error_g)
        if self.tau_factor < 1.0:
            # A faster approach stops at a higher flow: the overrun grows about with the square
            # of the speed-up (the flow at the stop and the time it takes to end it).
            pre_stop += max(base.num("_overrun_g") or 0.0, 0.0) * (1.0 / self.tau_factor ** 2 - 1.0)
        gains: dict[str, Any] = {"kp": round(kp, 5), "kd": round(kd, 5), "pre_stop_g": round(pre_stop, 3)}
        onsets = [v for v in (p.num("_onset_tilt_rad") for p in pours) if v is not None]
        if onsets:
            gains["approach_tilt_rad"] = round(max(min(onsets) - APPROACH_MARGIN_RAD, 0.0), 3)
        drip = base.num("_drip_g")
        drained = base.payload["gains"].get("drain_s")
        if (drip is not None and drip <= DRIP_READABLE_G) or (drip is None and isinstance(drained, (int, float)) and drained <= SHORT_DRAIN_S):
            gains["drain_s"] = SHORT_DRAIN_S
        return gains


def next_pour_step(pool: list[RememberedPour], same: bool, mass_g: float) -> PourStep:
    """Which remembered pour of ``pool`` the next pour of ``mass_g`` steps from, and how."""
    good = [p for p in pool if p.outcome in ("accurate", "near")]
    if not good:
        base = min(pool, key=lambda p: abs(p.error_g))
        if (base.num("_overrun_g") or 0.0) < SURGE_OVERRUN_G:
            return PourStep(base, KP_STEP, 1.0, "one step gentler onto the onset (a surge)", cite=False)
        return PourStep(base, 1.0, 1.0 / TAU_STEP, "one step gentler", cite=False)
    # The fastest pour that ended within half the tolerance: a near one is repeated with its
    # early stop corrected, an accurate one is explored from.
    base = min(good, key=lambda p: (p.tau, p.outcome != "accurate", p.num("_pour_s") or 1e9))
    tau = base.tau * TAU_STEP
    peak = base.num("_flow_peak_g_s")
    if peak:
        tau = max(tau, mass_g / (MAX_FLOW_SHARE * peak))
    # The weakest flow gain fitted for this liquid at this mass: the fit is noisy, and a flow
    # loop that is fast enough for the weakest is fast enough.
    fitted = [v for v in (p.num("_flow_gain_g_s_rad") for p in pool) if v]
    flow_gain = min(fitted) if fitted else None
    if flow_gain:
        tau = max(tau, (MIN_LOOP_SEPARATION / (base.gain("kp") * KP_STEP * flow_gain)) ** 0.5)
    missed_at = [p.tau for p in pool if p.outcome == "missed"]
    if same and base.outcome == "accurate" and tau < base.tau * 0.98 and not any(t <= tau * 1.02 for t in missed_at):
        # New gains: the base record is not what this pour uses, so it is not cited.
        return PourStep(base, KP_STEP, tau / base.tau, "explore one step faster", cite=False)
    return PourStep(base, 1.0, 1.0, "exploit" if base.outcome == "accurate" else "exploit a near miss", cite=True)
