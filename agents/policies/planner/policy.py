"""The offline planner policy: composes semantic skills and doses from its own chemistry model.

Deterministic for a given sequence of observations. What each method lets it use:

- ``act``: one plan at the start from the goal and a prior sample model; never replans.
- ``react``: only the raw readings it has seen (secant on its own dose/reading history).
- ``inner``: the structured state and the dose calculator, fitted to its measurements.
- ``labevolver``: as inner, plus the retrieved experience (effective reagent strength of this
  lab, typical total dose from a similar starting point, safety rules).

This module holds the method switch, recovery from exceptions and Act's one-shot plan; the
tasks' steps live beside it (``titration``, ``pour``, ``react``) and so does the use of
experience (``experience``).
"""

from __future__ import annotations

import json
from collections import deque
from typing import Any

from agents.chemistry_model import SampleModel
from agents.goals import Goal
from agents.methods import Method
from agents.policies.operator import OperatorContext, Proposal
from agents.policies.planner.experience import ExperienceSteps
from agents.policies.planner.pour import POUR_SETTLE_S, PourSteps, pour_vessels
from agents.policies.planner.precheck import PrecheckSteps
from agents.policies.planner.recovery import RecoverySteps, recovery_tag
from agents.policies.planner.react import raw_holding
from agents.policies.planner.titration import MAX_DOSE_G, MEASURE_AFTER, MIN_DOSE_G, TitrationSteps, measure_skill
from agents.skills.labskill import GRIP_LOST_FAULTS, action, believed_mass_g, expand, planned_grip_force_n

#: After a slip or a drop, the next grasp of that object closes at least this much harder.
GRIP_BOOST = 1.5


def slip_boost(obj: str, feedback: dict[str, Any], ctx: OperatorContext) -> float:
    """How much harder to close on ``obj`` after it slipped or dropped at ``grip_force_n``.

    The pads let go of a load they held by friction: the friction of that object against them
    is at most what holding its believed weight (with a carry's acceleration) at that force
    takes. When that bound is below the datasheet's pad friction, the grip the datasheet's sizing
    needs scales by their ratio (a wet or oily outside); never less than ``GRIP_BOOST``.
    """
    gripper = ctx.limits.get("gripper") or {}
    force = feedback.get("grip_force_n")
    mass = believed_mass_g(ctx.state.obj(obj), ctx.inventory.get(obj, {}))
    if not gripper.get("pad_friction") or not isinstance(force, (int, float)) or force <= 0 or mass is None:
        return GRIP_BOOST
    load_n = mass / 1000.0 * 9.81 * (1.0 + float(gripper.get("carry_accel_g", 0.5)))
    bound = load_n / (2.0 * float(force))
    return max(GRIP_BOOST, float(gripper["pad_friction"]) / bound)


class PlannerPolicy(TitrationSteps, PourSteps, ExperienceSteps, PrecheckSteps, RecoverySteps):
    name = "planner"

    def __init__(self) -> None:
        self.goal: Goal | None = None
        self.method: Method | None = None

    def reset(self, goal: Goal, method: Method) -> None:
        self.goal, self.method = goal, method
        self.queue: deque[tuple[str, dict[str, Any]]] = deque()
        self.model = SampleModel(water_g=goal.sample_ml)
        self.fitted_after: int = -1  # additions count at the last model fit
        self.used: list[str] = []
        self.planned_once = False
        self.blocks: dict[str, int] = {}
        self.experience_applied = False
        self.safety_used: list[str] = []  # safety records whose check pre-empted a block
        self.grip_boost: dict[str, float] = {}  # object -> factor on its planned grip after a slip or a drop
        self._reset_recovery()

    # ------------------------------------------------------------------ helpers

    def _label_molar(self, ctx: OperatorContext) -> dict[str, float]:
        out = {}
        for item in ctx.inventory.values():
            if item.get("kind") == "station" and item.get("label_molar"):
                out[item["reagent"]] = float(item["label_molar"])
        return out

    def _ground(self, act: dict[str, Any], ctx: OperatorContext) -> dict[str, Any]:
        """Fill the observed grasp point and the grip force into grasp actions, and where a vessel
        put down on a surface goes into place actions (theta_t from s_t).

        The force is what the gripper's datasheet says the object's believed mass needs (its
        tare on the inventory sheet and the liquid the state says it holds), with a margin:
        never the simulator's mass, which the agent cannot see.
        """
        if act["action"] == "place" and act["args"].get("location") in ("bench", "balance") and "at" not in act["args"] and ctx.state.A.holding:
            from agents.skills.placement import spot_on

            at = spot_on(act["args"]["location"], ctx.state.A.holding, ctx.state, ctx.inventory, ctx.limits)
            if at is not None:
                return {"action": "place", "args": {**act["args"], "at": at}}
            return act
        if act["action"] != "grasp":
            return act
        args = dict(act["args"])
        obj = ctx.state.obj(args["object"])
        if "at" not in args and obj is not None and obj.pose is not None:
            args["at"] = [round(v, 4) for v in obj.pose[:3]]
        gripper = ctx.limits.get("gripper")
        item = ctx.inventory.get(args["object"], {})
        mass = believed_mass_g(obj, item)
        if "force_n" not in args and gripper and mass is not None:
            force = planned_grip_force_n(mass, str(item.get("kind")), item.get("height_m"), gripper) * self.grip_boost.get(args["object"], 1.0)
            force = max(force, self._remembered_grip(args["object"], ctx))
            args["force_n"] = round(min(force, float(gripper.get("max_force_n", 70.0))), 1)
        return {"action": "grasp", "args": args}

    def _remembered_grip(self, obj: str, ctx: OperatorContext) -> float:
        """The grip a safety record says held ``obj`` after it slipped (LabEvolver), else 0 N."""
        if self.method is None or not self.method.experience:
            return 0.0
        best, used = 0.0, None
        for e in ctx.experience or []:
            force = e.payload.get("grip_force_n")
            if e.kind == "safety" and e.payload.get("object") == obj and e.payload.get("code") in GRIP_LOST_FAULTS \
                    and isinstance(force, (int, float)) and not isinstance(force, bool) and force > best:
                best, used = float(force), e.id
        if used is not None and used not in self.safety_used:
            self.safety_used.append(used)
        return best

    def _enqueue(self, intent: str, skill: dict[str, Any], ctx: OperatorContext) -> None:
        # ReAct keeps no structured state: its expansions are the plain templates.
        state = ctx.state if self.method is None or self.method.structured_state else None
        for i, atomic in enumerate(expand(skill, ctx.inventory, state, ctx.limits if state is not None else None)):
            self.queue.append((f"{intent} ({i + 1}: {atomic['action']})", atomic))

    def _proposal(self, intent: str, act: dict[str, Any], ctx: OperatorContext, why: dict[str, Any]) -> Proposal:
        if self.method is not None and self.method.structured_state and self.method.replans:
            intent, act = self._not_again(intent, act, ctx)
        act = self._ground(act, ctx)
        if self.method is not None and self.method.experience and ctx.experience and act.get("action") != "finish":
            screened = self._screen(intent, act, ctx)  # a known block: its remedy first, or stop
            if screened is not None:
                intent, act, why = screened[0], self._ground(screened[1], ctx), {**why, **screened[2]}
        raw = json.dumps({"thought": why, "action": act}, sort_keys=True)
        self.last_proposed = act
        return Proposal(intent, act, raw, list(dict.fromkeys(self.used + self.safety_used)), recovery=recovery_tag(intent))

    # ------------------------------------------------------------------ Operator

    def propose(self, ctx: OperatorContext) -> Proposal:
        assert self.goal is not None and self.method is not None, "call reset() first"
        exc = ctx.last_exception
        if exc is not None:
            self._on_exception(exc, ctx)
        self._skip_measuring_nothing(ctx)
        if self.queue:
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"plan": "continue"})
        if self.method.name == "act":
            return self._act(ctx)
        if self.goal.task in ("ph", "phec"):
            return self._titrate(ctx)
        return self._pour(ctx)

    def _skip_measuring_nothing(self, ctx: OperatorContext) -> None:
        """A pour that delivered nothing (by the balance) changed nothing worth measuring."""
        last = ctx.history[-1] if ctx.history else None
        if last is None or not last.get("ok") or last["action"].get("action") != "pour":
            return
        if float(last["feedback"].get("delivered_g", 1.0)) >= 0.02:
            return
        self.queue = deque((i, a) for i, a in self.queue if not i.startswith(MEASURE_AFTER))

    def _on_exception(self, exc: dict[str, Any], ctx: OperatorContext) -> None:
        """Replan from a gate block, a veto or a lab fault: clear the plan, recover, go on.

        Recovery first puts down whatever the hand holds after a fault (a stopped pour leaves
        the tube in the hand), refreshes the state from the camera where a pose is in doubt,
        and gives up (empty-handed) when the same exception keeps coming back.
        """
        code = exc.get("code") or "unknown"
        self.blocks[code] = self.blocks.get(code, 0) + 1
        if not self.method.replans:
            return  # Act keeps its plan: a blocked step is dropped, the rest goes on
        if code in GRIP_LOST_FAULTS:
            # The grip did not hold what the agent believed: the next grasp of it closes harder
            # (whichever way round the fault is taken next).
            fb = ctx.history[-1].get("feedback", {}) if ctx.history else {}
            obj = fb.get("dropped") or fb.get("slipped")
            if obj:
                self.grip_boost[obj] = self.grip_boost.get(obj, 1.0) * slip_boost(obj, fb, ctx)
        if self.method.structured_state and self._recover(exc, ctx):
            return  # a way round it (ways.WAYS), or a stop with why
        self.queue.clear()
        held = ctx.state.A.holding if self.method.structured_state else raw_holding(ctx.history)
        if self.blocks[code] > 3:
            if held is not None:
                self.queue.append((f"put {held} back before stopping", action("place", location="home")))
            self.queue.append(("give up: the same exception keeps coming back", action("finish", report=f"stopped: repeated {code}")))
            return
        if code in ("phys.unlocated", "grasp.missed", "grasp.blocked", "grasp.one_finger", "object.dropped"):
            self.queue.append(("refresh the state from the camera", action("observe")))
        if held is not None and (code in ("proc.hands_full", "proc.wrong_tool", "proc.wrong_station", "proc.tool_in_hand_to_finish") or exc.get("source") == "dispatch"):
            self.queue.append((f"put {held} back first", action("place", location="home")))
        if code == "proc.tool_in_hand_to_finish":
            self.queue.append(("report", action("finish", report=f"stopped after {len(ctx.state.additions)} additions")))
        if code == "proc.unstirred":
            self._enqueue("stir before measuring", measure_skill(), ctx)
        if code == "proc.probe_dirty":
            self.queue.appendleft(("rinse the probe", action("rinse")))

    # ------------------------------------------------------------------ act: one plan

    def _act(self, ctx: OperatorContext) -> Proposal:
        if self.planned_once:
            return self._proposal("plan exhausted", action("finish", report="one-shot plan done"), ctx, {})
        self.planned_once = True
        goal, labels = self.goal, self._label_molar(ctx)
        skills: list[tuple[str, dict[str, Any]]] = [("measure the sample", measure_skill())]
        if goal.task == "pour":
            src, dst = pour_vessels(ctx.inventory)
            if src is not None and dst is not None:
                gains, _ = self._pour_gains(ctx, goal.target_mass_g or 0.0, first=True)
                skills = [
                    ("take the source", action("grasp", object=src)),
                    (f"pour {goal.target_mass_g} g", action("pour", target=dst, mass_g=goal.target_mass_g, **gains)),
                    ("put the source back", action("place", location="home")),
                    ("let the balance settle", action("wait", duration_s=POUR_SETTLE_S)),
                ]
        if goal.task in ("ph", "phec"):
            # Prior: a typical sample (1 mM phosphate, pH 7); no reading informs the plan.
            self.model.fit_buffer(7.0, 150.0)
            reagent = "HCl" if goal.target_ph < 7.0 else "NaOH"
            grams = round(min(max(self.model.dose_for(reagent, goal.target_ph, {}, labels), MIN_DOSE_G), MAX_DOSE_G), 3)
            if goal.task == "phec" and "KCl" in labels:
                kcl = round(self.model.dose_for_ec("KCl", goal.target_ec_us_cm, {reagent: grams}, labels), 3)
                if kcl > 0:
                    skills.append((f"add {kcl} g KCl", {"action": "add_reagent", "args": {"reagent": "KCl", "mass_g": max(kcl, MIN_DOSE_G), "target": "beaker"}}))
            skills.append((f"add {grams} g {reagent}", {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": grams, "target": "beaker"}}))
            skills.append(("measure the result", measure_skill()))
        for intent, skill in skills:
            self._enqueue(intent, skill, ctx)
        self.queue.append(("report", action("finish", report="one-shot plan executed")))
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, {"plan": [s[1] for s in skills]})
