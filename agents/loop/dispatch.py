"""Dispatch of an approved action: a digital tool on the agent's side, or an atomic action in
the lab followed by the Observer's update s_{t+1} = U(s_t, a_t, y_{t+1}).

Every dispatched action joins the trajectory with the experience ids its proposal used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from agents.loop.assistance import AssistanceAnswer
from agents.loop.outcomes import Dispatched
from agents.loop.trajectory import ActionRecord
from agents.perception.observer import Observer
from agents.skills.labskill import ATOMIC_NAMES, TOOLS, grasp_event, grasp_failed
from agents.skills.toolbox import ToolError

if TYPE_CHECKING:
    from agents.loop.ports import StepHost

TOOL_NAMES = frozenset(t.name for t in TOOLS)


class Dispatcher:
    """Runs approved actions for one trial runner, updating its state and its trajectory."""

    def __init__(self, runner: "StepHost", observer: Observer):
        self.runner, self.observer = runner, observer

    def dispatch(self, act: dict[str, Any], used_experience: list[str], intent: str = "", recovery: dict[str, str] | None = None) -> Dispatched:
        name = act["action"]
        if name in TOOL_NAMES:
            ok, fb = self._tool(act)
        elif name == "request_assistance":
            ok, fb = self._assistance(act)
        elif name not in ATOMIC_NAMES:
            ok, fb = False, {"fault": "dispatch.not_atomic", "message": f"{name} is a semantic skill: expand it into atomic actions"}
            self.runner.emit("dispatch", {"action": act, "ok": False, **fb, "feedback": {}, "lab_time_s": 0.0})
        else:
            ok, fb = self._atomic(act)
        r = self.runner
        r.trajectory.actions.append(ActionRecord(r.step_no, act, ok, fb, tuple(used_experience), len(r.state.additions), intent,
                                                 round(float(r.lab.clock()), 6), recovery))
        return Dispatched(act, ok, fb)

    def _tool(self, act: dict[str, Any]) -> tuple[bool, dict[str, Any]]:
        """Digital tools are answered on the agent's side: no lab time, no lab state."""
        r, name = self.runner, act["action"]
        try:
            fb = {"tool": name, **r.toolbox.call(name, act.get("args", {}), r.state)}
            ok, fault, message = True, None, "ok"
        except ToolError as exc:
            fb = {"tool": name}
            ok, fault, message = False, exc.code, str(exc)
        r.emit("dispatch", {"action": act, "ok": ok, "fault": fault, "message": message, "feedback": fb, "lab_time_s": 0.0})
        r.record_step(act, {"ok": ok, "fault": fault, "feedback": fb}, verdict={"allowed": True})
        if not ok:
            fb = {**fb, "fault": fault, "message": message}
        return ok, fb

    def _assistance(self, act: dict[str, Any]) -> tuple[bool, dict[str, Any]]:
        """Ask the runner's assistant; done: the lab carries the job out (it may still say it
        cannot on this bench), cannot: nothing reaches the lab."""
        r = self.runner
        request = dict(act.get("args") or {})
        r.emit("assistance", {"request": request, "asked_by": "agent"})
        answer = r.assistant.answer(request)
        if answer.done:
            ok, fb = self._atomic(act)
            if not ok:
                answer = AssistanceAnswer(False, "the lab", str(fb.get("message") or fb.get("fault") or "not on this bench"))
        else:
            ok, fb = False, {"fault": "assist.cannot", "message": f"{answer.by}: {answer.note or 'cannot'}"}
            result = {"action": act, "ok": False, "fault": "assist.cannot", "message": fb["message"], "feedback": {}, "lab_time_s": 0.0}
            r.emit("dispatch", result)
            r.record_step(act, {"ok": False, "fault": "assist.cannot", "feedback": {}}, verdict={"allowed": True})
            # The Observer keeps what was declined, so the gate refuses asking again.
            r.state = self.observer.update(r.state, act, False, {}, "assist.cannot", r.lab.read_sensors())
        r.trajectory.assistance.append({"step": r.step_no, "request": request, **answer.to_dict()})
        r.emit("assistance", {"request": request, **answer.to_dict()})
        return ok, fb

    def _atomic(self, act: dict[str, Any]) -> tuple[bool, dict[str, Any]]:
        r, name = self.runner, act["action"]
        state = r.state
        result = r.lab.execute(act)
        readings = r.lab.read_sensors()
        new_state = self.observer.update(state, act, result.ok, result.feedback, result.fault, readings)
        # Re-observe after anything was put down: an off-centre grasp moves an object a few mm
        # every time it is placed, and only the camera can tell where it ended up.
        if result.ok and name in ("observe", "place", "request_assistance", "swap_bottle"):
            frame = r.lab.capture_rgbd()
            self.observer.refresh(new_state, frame)
            r.camera(frame)
        fb = dict(result.feedback)
        if name == "pour" and len(new_state.pours) > len(state.pours):
            # What arrived, by the balance (the Observer's account), for the policy and the Strategist.
            fb["delivered_g"] = new_state.pours[-1]["delivered_g"]
        if not result.ok:
            fb.update(fault=result.fault, message=result.message)
        r.sensor_samples()  # what the instruments showed during the action, at their own rate
        r.emit("dispatch", {"action": act, "ok": result.ok, "fault": result.fault, "message": result.message, "feedback": result.feedback, "lab_time_s": round(result.lab_time_s, 3)})
        if grasp_failed(result.fault):
            r.emit("grasp", grasp_event(act, result.fault, result.message, result.feedback))
        r.record_step(act, {"ok": result.ok, "fault": result.fault, "feedback": {k: v for k, v in result.feedback.items() if k != "tool_pose"}}, verdict={"allowed": True})
        r.sensor(readings)
        r.emit("state", new_state.to_dict())
        r.state = new_state
        return result.ok, fb
