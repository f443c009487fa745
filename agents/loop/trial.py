"""The trial loop: observe, retrieve, propose, gate, decide, dispatch, update, checkpoint; then
extract experience and maintain the bank.

Everything that happens is an event on the trial's ``EventStream``. The loop talks to the lab
only through ``LabInterface`` and to memory only through the bank's public API.
"""

from __future__ import annotations

import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable

from agents.safety import gate as gate_mod
from agents.evolution import strategist
from agents.safety.approval import AutoApprover, Approver, action_hash
from agents.perception.camera import camera_payload
from agents.loop.events import EventStream
from agents.goals import Goal
from agents.lab_interface import LabInterface
from agents.skills.labskill import ALL_SKILLS, ATOMIC_NAMES, TOOLS
from agents.methods import Method
from agents.perception.observer import Observer
from agents.policies.operator import OperatorContext, Policy
from agents.state import LabState, state_fingerprint
from agents.loop.supervisor import Supervisor
from agents.skills.toolbox import ToolBox, ToolError


@dataclass(kw_only=True)
class TrialConfig:
    goal: Goal
    method: Method
    seed: int = 0
    lab_id: str = "lab-1"
    lab_profile_id: str = ""
    max_steps: int = 120
    retrieve_k: int = 5
    camera_events: bool = True
    trial_id: str | None = None
    fiducials: bool = False  # the Observer also decodes ArUco tags on labware
    supervisor_every: int = 6  # Supervisor checkpoint period, dispatched steps


@dataclass
class TrialControl:
    """Set from another thread (the console): stop now, or pause at the next checkpoint.

    A pause ends when ``resume`` is set, when ``pause_at_checkpoint`` is cleared again, or on
    ``stop``. Methods without a Supervisor (Act, ReAct) pause after the next step instead.
    """

    stop: threading.Event = field(default_factory=threading.Event)
    pause_at_checkpoint: threading.Event = field(default_factory=threading.Event)
    resume: threading.Event = field(default_factory=threading.Event)


@dataclass
class TrialResult:
    trial_id: str
    task: str
    method: str
    policy: str
    seed: int
    success: bool
    additions: int
    gate_intercepts: int
    lab_time_s: float
    wall_time_s: float
    final: dict[str, Any]
    steps: int
    vetoes: int
    memory_changes: int
    lab_profile_id: str
    recording: str | None = None
    report: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def new_trial_id(task: str, seed: int) -> str:
    return f"{task}-s{seed}-{uuid.uuid4().hex[:6]}"


class TrialRunner:
    def __init__(
        self,
        lab: LabInterface,
        policy: Policy,
        cfg: TrialConfig,
        *,
        bank: Any = None,
        approver: Approver | None = None,
        subscribers: list[Callable[[dict[str, Any]], None]] | None = None,
        control: TrialControl | None = None,
    ):
        self.lab, self.policy, self.cfg = lab, policy, cfg
        self.bank = bank if cfg.method.experience else None
        self.approver = approver or AutoApprover()
        self.control = control or TrialControl()
        self.trial_id = cfg.trial_id or new_trial_id(cfg.goal.task, cfg.seed)
        self.stream = EventStream(self.trial_id, lab.clock)
        for fn in subscribers or []:
            self.stream.subscribe(fn)
        self.state: LabState | None = None

    # ------------------------------------------------------------------ helpers

    def _emit(self, type_: str, data: dict[str, Any]) -> None:
        self.stream.emit(type_, data)

    def _sensor(self, readings: Any) -> None:
        self._emit("sensor", {"balance_g": readings.balance_g, "balance_stable": readings.balance_stable, "ph": readings.ph, "ec_us_cm": readings.ec_us_cm})

    def _camera(self, frame: Any) -> None:
        if self.cfg.camera_events:
            self._emit("camera", camera_payload(frame))

    def _retrieve(self, state: LabState, step: int) -> list[dict[str, Any]]:
        if self.bank is None:
            return []
        goal = self.cfg.goal
        features: dict[str, float | str] = {"task": goal.task, "lab_id": self.cfg.lab_id, **state.features()}
        if goal.target_ph is not None:
            features["target_ph"] = goal.target_ph
        hits = self.bank.retrieve(goal.task, goal.text(), features, k=self.cfg.retrieve_k, trial_id=self.trial_id, step=step)
        out = [{"id": h.experience.id, "kind": h.experience.kind, "score": round(float(h.score), 4), "record_score": h.experience.score, "text": h.experience.text, "payload": h.experience.payload, "condition": h.experience.condition} for h in hits]
        self._emit("retrieval", {"query": {"goal": goal.text(), "features": features}, "ids": [o["id"] for o in out], "scores": [o["score"] for o in out], "texts": [o["text"] for o in out], "experience": out})
        return [{**o, "score": o["record_score"]} for o in out]

    # ------------------------------------------------------------------ the loop

    def run(self) -> TrialResult:
        cfg, goal = self.cfg, self.cfg.goal
        wall0 = time.perf_counter()
        self.lab.reset(seed=cfg.seed, scenario=goal.scenario)
        inventory_list = self.lab.inventory()
        inventory = {i["id"]: i for i in inventory_list}
        limits = self.lab.robot_limits()
        self._emit("trial.start", {"trial_id": self.trial_id, "goal": goal.to_dict(), "goal_text": goal.text(), "task": goal.task, "method": cfg.method.name, "policy": self.policy.name, "seed": cfg.seed, "lab_id": cfg.lab_id, "lab_profile_id": cfg.lab_profile_id})
        if self._bank_for_records() is not None:
            self._bank_for_records().record_trial(self.trial_id, goal.task, cfg.method.name, self.policy.name, cfg.seed, cfg.lab_id, goal.to_dict())

        observer = Observer(inventory_list, sample_ml=goal.sample_ml, fiducials=cfg.fiducials)
        self.toolbox = ToolBox(inventory, sample_ml=goal.sample_ml)
        frame = self.lab.capture_rgbd()
        self._camera(frame)
        readings = self.lab.read_sensors()
        state = observer.initial_state(frame, readings)
        self.state = state
        self._emit("state", state.to_dict())
        self._sensor(readings)

        experience = self._retrieve(state, 0)
        used_ids: set[str] = set()
        self.policy.reset(goal, cfg.method)
        supervisor = Supervisor(goal, every_steps=cfg.supervisor_every) if cfg.method.supervisor else None
        checkpoint: dict[str, Any] | None = None
        last_exception: dict[str, Any] | None = None
        history: list[dict[str, Any]] = []
        blocks: list[dict[str, Any]] = []
        vetoes: list[dict[str, Any]] = []
        report = ""
        step = 0
        finished = False
        skills = [*ALL_SKILLS.values()]

        while step < cfg.max_steps and not self.control.stop.is_set():
            step += 1
            self.stream.step = step
            ctx = OperatorContext(goal=goal, state=state, inventory=inventory, skills=skills, experience=experience, checkpoint=checkpoint, last_exception=last_exception, history=history, step=step, structured_state=cfg.method.structured_state)
            proposal = self.policy.propose(ctx)
            used_ids.update(proposal.used_experience)
            act = proposal.action
            self._emit("proposal", proposal.to_dict())

            verdict = self._gate(act, state, inventory, limits)
            if not verdict.allowed:
                blocks.append({**verdict.to_dict(), "action": act.get("action") if isinstance(act, dict) else None, "step": step})
                last_exception = {"source": "gate", **verdict.to_dict()}
                self._record_step(step, act, verdict.to_dict(), {"dispatched": False})
                continue

            decision = self.approver.decide(act, {"step": step, "intent": proposal.intent, "verdict": verdict.to_dict(), "state": state})
            if self.control.stop.is_set():
                # Stopped while a person was being asked: the cancelled request is no veto
                # (it must not downvote experience or become a safety rule), and nothing runs.
                report = report or "stopped from the console"
                break
            if decision.kind == "edit":
                # An edited action is a new action: it must pass the gate on its own.
                act = decision.action
                if self.bank is not None and proposal.used_experience and decision.by == "human":
                    # A person corrected an action that experience informed: that experience
                    # was not good enough as it stands.
                    self._memory_events(self.bank.feedback(proposal.used_experience, vote=-1, reason=f"human edit: {decision.reason or 'action edited'}", trial_id=self.trial_id, step=step))
                verdict = self._gate(act, state, inventory, limits)
                self._emit("decision", {**decision.to_dict(), "regated": verdict.to_dict()})
                if not verdict.allowed:
                    blocks.append({**verdict.to_dict(), "action": act.get("action"), "step": step})
                    last_exception = {"source": "gate", **verdict.to_dict()}
                    self._record_step(step, act, verdict.to_dict(), {"dispatched": False, "edited": True})
                    continue
            else:
                self._emit("decision", decision.to_dict())
            if decision.kind == "veto":
                vetoes.append({"action": act.get("action"), "reason": decision.reason, "step": step, "by": decision.by})
                last_exception = {"source": "human", "layer": "human", "code": "human.veto", "message": decision.reason or "vetoed", "remedy": "propose something else"}
                if self.bank is not None and proposal.used_experience:
                    changes = self.bank.feedback(proposal.used_experience, vote=-1, reason=f"human veto: {decision.reason}", trial_id=self.trial_id, step=step)
                    self._memory_events(changes)
                self._record_step(step, act, verdict.to_dict(), {"dispatched": False, "vetoed": True})
                if decision.by != "human" and sum(1 for v in vetoes if v["by"] == decision.by) > 3:
                    report = f"stopped: {decision.by} keeps vetoing ({decision.reason})"
                    break
                continue
            if action_hash(act) != decision.action_hash:
                raise RuntimeError("dispatch refused: the action differs from the approved one")
            # The state may have moved on while a person decided (the console refreshed it from
            # the camera): what was approved is gated again against the state it will meet.
            current = self.state if self.state is not None else state
            if state_fingerprint(current) != state_fingerprint(state):
                state = current
                verdict = self._gate(act, state, inventory, limits)
                if not verdict.allowed:
                    blocks.append({**verdict.to_dict(), "action": act.get("action"), "step": step})
                    last_exception = {"source": "gate", **verdict.to_dict()}
                    self._record_step(step, act, verdict.to_dict(), {"dispatched": False, "regated": True})
                    continue

            state, ok, fb = self._dispatch(act, state, observer)
            history.append({"step": step, "action": act, "ok": ok, "feedback": fb})
            last_exception = None if ok else {"source": "dispatch", "layer": "dispatch", "code": fb.get("fault"), "message": fb.get("message"), "remedy": "replan from the fault"}
            if act.get("action") == "finish" and ok:
                report = act["args"].get("report", "")
                finished = True
                break
            if supervisor is not None and supervisor.due(act.get("action", ""), ok):
                faults = [str(h["feedback"].get("fault")) for h in history if not h["ok"] and h["feedback"].get("fault")]
                checkpoint = supervisor.checkpoint(state, step, len(blocks), block_codes=[str(b.get("code")) for b in blocks], faults=faults)
                self._emit("checkpoint", checkpoint)
                if self.bank is not None:
                    experience = self._retrieve(state, step)
                self._pause_if_asked(step)
            elif supervisor is None:
                # Act and ReAct take no checkpoints: a pause takes effect after the step.
                self._pause_if_asked(step)

        if self.control.stop.is_set() and not report:
            report = f"stopped from the console after step {step}"
        final = self._final(state)
        if goal.task == "pour" and final.get("balance_g") is not None:
            # The receiving beaker stands on the balance, tared empty at the start.
            final["mass_g"] = final["balance_g"]
        success = finished and goal.reached(final)
        changes_n = 0
        trajectory = {"trial_id": self.trial_id, "state": state.to_dict(), "blocks": blocks, "vetoes": vetoes, "success": success, "steps": step, "actions": history, "notes": list(self.toolbox.notes), "labels": {i["reagent"]: i["label_molar"] for i in inventory_list if i.get("kind") == "station" and i.get("label_molar")}}
        if self.bank is not None:
            new = strategist.extract(trajectory, goal, cfg.lab_id)
            changes = self.bank.maintain(new, sorted(used_ids), success, self.trial_id)
            changes_n = len(changes)
            self._memory_events(changes)
        result = TrialResult(
            trial_id=self.trial_id,
            task=goal.task,
            method=cfg.method.name,
            policy=self.policy.name,
            seed=cfg.seed,
            success=bool(success),
            additions=len(state.additions),
            gate_intercepts=len(blocks),
            lab_time_s=round(self.lab.clock(), 2),
            wall_time_s=round(time.perf_counter() - wall0, 3),
            final=final,
            steps=step,
            vetoes=len(vetoes),
            memory_changes=changes_n,
            lab_profile_id=cfg.lab_profile_id,
            report=report,
        )
        if self._bank_for_records() is not None:
            self._bank_for_records().finish_trial(self.trial_id, result.success, {k: v for k, v in result.to_dict().items() if k not in ("final",)} | {"final": final}, ended_lab_s=result.lab_time_s)
        self._emit("trial.end", result.to_dict())
        return result

    # ------------------------------------------------------------------ parts of a step

    def _pause_if_asked(self, step: int) -> None:
        """Wait here for ``control.resume`` when a pause was asked for (the console's pause)."""
        if not self.control.pause_at_checkpoint.is_set():
            return
        self._emit("log", {"level": "info", "message": f"paused after step {step}; waiting to be resumed", "name": "trial.pause"})
        # Resumed by ``resume``, by withdrawing the pause request, or by a stop.
        while not self.control.resume.wait(0.1):
            if self.control.stop.is_set() or not self.control.pause_at_checkpoint.is_set():
                break
        self.control.resume.clear()
        self.control.pause_at_checkpoint.clear()
        if not self.control.stop.is_set():
            self._emit("log", {"level": "info", "message": "resumed", "name": "trial.resume"})

    def _bank_for_records(self) -> Any:
        """Every method records trials and steps for SQL analysis when a bank is given."""
        return getattr(self, "_records_bank", None)

    def attach_records(self, bank: Any) -> None:
        self._records_bank = bank

    def _record_step(self, step: int, act: Any, verdict: dict[str, Any], result: dict[str, Any]) -> None:
        bank = self._bank_for_records()
        if bank is not None:
            bank.record_step(self.trial_id, step, act if isinstance(act, dict) else {"raw": repr(act)}, verdict, result, t_lab=self.lab.clock())

    def _gate(self, act: Any, state: LabState, inventory: dict[str, Any], limits: dict[str, Any]) -> gate_mod.GateVerdict:
        verdict = gate_mod.check(act, gate_mod.GateContext(state, inventory, limits))
        self._emit("gate", verdict.to_dict())
        return verdict

    def _dispatch(self, act: dict[str, Any], state: LabState, observer: Observer) -> tuple[LabState, bool, dict[str, Any]]:
        name = act["action"]
        if name in {t.name for t in TOOLS}:
            # Digital tools are answered on the agent's side: no lab time, no lab state.
            try:
                fb = {"tool": name, **self.toolbox.call(name, act.get("args", {}), state)}
                ok, fault, message = True, None, "ok"
            except ToolError as exc:
                fb = {"tool": name}
                ok, fault, message = False, exc.code, str(exc)
            self._emit("dispatch", {"action": act, "ok": ok, "fault": fault, "message": message, "feedback": fb, "lab_time_s": 0.0})
            self._record_step(self.stream.step, act, {"allowed": True}, {"ok": ok, "fault": fault, "feedback": fb})
            if not ok:
                fb = {**fb, "fault": fault, "message": message}
            return state, ok, fb
        if name not in ATOMIC_NAMES:
            fb = {"fault": "dispatch.not_atomic", "message": f"{name} is a semantic skill: expand it into atomic actions"}
            self._emit("dispatch", {"action": act, "ok": False, **fb, "feedback": {}, "lab_time_s": 0.0})
            return state, False, fb
        result = self.lab.execute(act)
        readings = self.lab.read_sensors()
        new_state = observer.update(state, act, result.ok, result.feedback, result.fault, readings)
        # Re-observe after anything was put down: an off-centre grasp moves an object a few mm
        # every time it is placed, and only the camera can tell where it ended up.
        if result.ok and name in ("observe", "place"):
            frame = self.lab.capture_rgbd()
            observer.refresh(new_state, frame)
            self._camera(frame)
        fb = dict(result.feedback)
        if name == "pour" and len(new_state.pours) > len(state.pours):
            # What arrived, by the balance (the Observer's account), for the policy and the Strategist.
            fb["delivered_g"] = new_state.pours[-1]["delivered_g"]
        if not result.ok:
            fb.update(fault=result.fault, message=result.message)
        self._emit("dispatch", {"action": act, "ok": result.ok, "fault": result.fault, "message": result.message, "feedback": result.feedback, "lab_time_s": round(result.lab_time_s, 3)})
        self._record_step(self.stream.step, act, {"allowed": True}, {"ok": result.ok, "fault": result.fault, "feedback": {k: v for k, v in result.feedback.items() if k != "tool_pose"}})
        self._sensor(readings)
        self._emit("state", new_state.to_dict())
        self.state = new_state
        return new_state, result.ok, fb

    def _memory_events(self, changes: list[Any]) -> None:
        for ch in changes:
            self._emit("memory", ch.to_dict() if hasattr(ch, "to_dict") else dict(ch.__dict__))

    @staticmethod
    def _final(state: LabState) -> dict[str, Any]:
        """Final measured values: the last reading, if nothing was added after it."""
        final: dict[str, Any] = {}
        if state.readings and state.readings[-1].get("after_additions") == len(state.additions):
            last = state.readings[-1]
            if last.get("ph") is not None:
                final["ph"] = last["ph"]
            if last.get("ec_us_cm") is not None:
                final["ec_us_cm"] = last["ec_us_cm"]
        if state.O.balance_g is not None:
            final["balance_g"] = state.O.balance_g
        return final
