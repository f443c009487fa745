"""The trial loop: observe, retrieve, then step (propose, gate, decide, dispatch, update,
checkpoint) until the policy finishes or the trial is stopped; then whatever the caller handed
in to run after the trial (``AfterTrial``: for LabEvolver, the outer loop).

Everything that happens is an event on the trial's ``EventStream``. The loop talks to the lab
only through ``LabInterface`` and to memory only through the bank's public API. Its
collaborators (lab, policy, approver, bank, what runs after the trial) come in through the
constructor, built by the caller; the loop builds none of them. What a step comes to is one of
the types in ``agents.loop.outcomes``, handled in one place (``_settle``). The trial's result
carries what happened (its trajectory) and what was learned, so no harness rebuilds them.
"""

from __future__ import annotations

import threading
import time
import uuid
from dataclasses import dataclass, field, replace
from typing import Any

from agents.lab_interface import LabInterface
from agents.loop.after import NOTHING_LEARNED, AfterTrial, Learned
from agents.loop.assistance import Assistant, NoAssistant
from agents.loop.binding import FrozenAction
from agents.loop.config import TrialConfig
from agents.loop.decide import Approved, decide
from agents.loop.dispatch import Dispatcher
from agents.loop.events import EventStream
from agents.loop.outcomes import Blocked, Dispatched, Finished, Outcome, Refused, Stopped, Vetoed
from agents.loop.ports import Subscriber, TrialBank
from agents.loop.supervisor import Supervisor
from agents.loop.trajectory import Block, Trajectory
from agents.methods import get_method
from agents.perception.camera import camera_payload
from agents.perception.observer import Observer
from agents.policies.llm_costs import ModelCosts
from agents.policies.operator import OperatorContext, Policy, Proposal, RetrievedExperience
from agents.safety import gate as gate_mod
from agents.safety.approval import Approver, AutoApprover
from agents.skills.labskill import ALL_SKILLS
from agents.skills.toolbox import ToolBox
from agents.state import LabState, state_fingerprint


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
    #: What the trial's model requests cost (``agents.policies.llm_costs.ModelCosts.to_dict``:
    #: requests, tokens, latency, retries, parse failures, refusals); None when no model was asked.
    llm: dict[str, Any] | None = None
    #: Requests for help the trial made (answered done or cannot).
    assistance_requests: int = 0
    #: What happened: every dispatched action with its feedback, blocks, vetoes, notes, the
    #: experience retrieved and used, and the final state (not in ``to_dict``: the summary).
    trajectory: Trajectory | None = field(default=None, repr=False, compare=False)
    #: What the outer loop took from the trial (nothing for methods without experience).
    learned: Learned = field(default=NOTHING_LEARNED, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The summary: what the headless JSON, the ``trial.end`` event and the bank's row carry."""
        return {k: v for k, v in self.__dict__.items() if k not in ("trajectory", "learned")}


def bench_facts(inventory: dict[str, dict[str, Any]], state: LabState) -> dict[str, Any]:
    """What the sheet says of the bench that physics-scoped safety records hold under: the
    capacity of the sample's vessel and the sample's volume (mL)."""
    vessel = inventory.get(state.sample_vessel(), {})
    out: dict[str, Any] = {}
    if vessel.get("capacity_ml") is not None:
        out["sample_vessel_ml"] = float(vessel["capacity_ml"])
    if vessel.get("sample_ml") is not None:
        out["sample_ml"] = float(vessel["sample_ml"])
    return out


def new_trial_id(task: str, seed: int) -> str:
    return f"{task}-s{seed}-{uuid.uuid4().hex[:6]}"


#: Safety records retrieved when there are more than the top K: the policy checks each one's
#: rule exactly against an action, so more of them cost little and miss nothing.
SAFETY_K = 12
#: An approver that is not a person and vetoes more often than this in one trial stops it.
MAX_RULE_VETOES = 3


class TrialRunner:
    """One trial: ``run()`` once. ``step()`` is one turn of the inner loop."""

    def __init__(
        self,
        lab: LabInterface,
        policy: Policy,
        cfg: TrialConfig,
        *,
        bank: TrialBank | None = None,
        after: AfterTrial | None = None,
        approver: Approver | None = None,
        subscribers: list[Subscriber] | None = None,
        control: TrialControl | None = None,
        assistant: Assistant | None = None,
    ):
        """Args:
            bank: The experience bank retrieval reads (only for methods that use experience).
            after: What runs once the trial has ended (LabEvolver's caller hands in
                ``agents.evolution.outer.OuterLoop``); None: nothing is learned.
            assistant: Who answers a request for help (``agents.loop.assistance``); None: nobody.
        """
        self.lab, self.policy, self.cfg = lab, policy, cfg
        self.method = get_method(cfg.method)
        self.bank = bank if self.method.experience else None
        self.after = after
        self.approver = approver or AutoApprover()
        self.assistant: Assistant = assistant or NoAssistant()
        self.control = control or TrialControl()
        self.trial_id = cfg.trial_id or new_trial_id(cfg.goal.task, cfg.seed)
        self.stream = EventStream(self.trial_id, lab.clock)
        for fn in subscribers or []:
            self.stream.subscribe(fn)
        # A part that asks a model puts each request on this trial's stream (an ``llm`` event).
        for part in (policy, after):
            if hasattr(part, "bind_events"):
                part.bind_events(self.emit)
        self.model_costs = ModelCosts()  # the trial's totals, summed from its own llm events
        self.stream.subscribe(self.model_costs)
        self.state: LabState | None = None
        self._records_bank: TrialBank | None = None
        self._recording: str | None = None
        self._last_verdict: dict[str, Any] = {}

    def attach_records(self, bank: TrialBank, recording: str | None = None) -> None:
        """Every method records trials and steps for SQL analysis when a bank is given.

        ``recording``: the MCAP file this trial is written to, so SQL can point into it.
        """
        self._records_bank, self._recording = bank, recording

    # ------------------------------------------------------------------ the loop

    def run(self) -> TrialResult:
        wall0 = time.perf_counter()
        self._start()
        end: Finished | Stopped | None = None
        while self.step_no < self.cfg.max_steps and not self.control.stop.is_set():
            outcome = self.step()
            if isinstance(outcome, (Finished, Stopped)):
                end = outcome
                break
        report = end.report if end is not None else ""
        if self.control.stop.is_set() and not report:
            report = f"stopped from the console after step {self.step_no}"
        return self._end(isinstance(end, Finished), report, wall0)

    def step(self) -> Outcome:
        """Propose, gate, decide, dispatch; the outcome settled (recorded, fed back)."""
        self.step_no += 1
        self.stream.step = self.step_no
        proposal = self.policy.propose(self._context())
        self.trajectory.used.update(proposal.used_experience)
        self.emit("proposal", proposal.to_dict())
        state = self.state
        frozen = FrozenAction.of(proposal.action)
        verdict = self.gate(frozen.thaw() if frozen is not None else proposal.action, state)
        if not verdict.allowed:
            outcome: Outcome = Blocked(Block.of(verdict.to_dict(), proposal.action, self.step_no), proposal.action)
        elif frozen is None:
            outcome = Refused("approval.not_json", "the proposed action is not plain JSON: it cannot be bound to an approval", "propose a JSON object", proposal.action)
        else:
            outcome = self._approve_and_dispatch(proposal, frozen, verdict, state)
        return self._settle(outcome, proposal)

    def _approve_and_dispatch(self, proposal: Proposal, frozen: FrozenAction, verdict: gate_mod.GateVerdict, state: LabState) -> Outcome:
        decided = decide(self, proposal, frozen, verdict, state)
        if not isinstance(decided, Approved):
            return decided
        # The state may have moved on while a person decided (the console refreshed it from
        # the camera): what was approved is gated again against the state it will meet.
        if state_fingerprint(self.state) != state_fingerprint(state):
            again = self.gate(decided.action.thaw(), self.state)
            if not again.allowed:
                return Blocked(Block.of(again.to_dict(), decided.action.thaw(), self.step_no), decided.action.thaw(), {"regated": True})
        return self.dispatcher.dispatch(decided.action.thaw(), proposal.used_experience, proposal.intent, proposal.recovery)

    def _settle(self, outcome: Outcome, proposal: Proposal) -> Outcome:
        """Record the outcome, feed it back to the policy and the bank; the one place that does."""
        self.last_exception = outcome.exception() if not isinstance(outcome, (Finished, Stopped)) else None
        if isinstance(outcome, Blocked):
            self.trajectory.blocks.append(outcome.block)
            self.record_step(outcome.action, {"dispatched": False, **outcome.flags})
        elif isinstance(outcome, Vetoed):
            return self._vetoed(outcome, proposal)
        elif isinstance(outcome, Refused):
            self.record_step(outcome.action, {"dispatched": False, "refused": outcome.code})
        elif isinstance(outcome, Dispatched):
            if outcome.action.get("action") == "finish" and outcome.ok:
                return Finished(outcome.action["args"].get("report", ""))
            self._after_dispatch(outcome)
        return outcome

    def _vetoed(self, outcome: Vetoed, proposal: Proposal) -> Outcome:
        veto = outcome.veto
        self.trajectory.vetoes.append(veto)
        if outcome.downvote:
            self.downvote(proposal, f"human veto: {veto.reason}")
        self.record_step(outcome.action, {"dispatched": False, "vetoed": True})
        if veto.by != "human" and sum(1 for v in self.trajectory.vetoes if v.by == veto.by) > MAX_RULE_VETOES:
            return Stopped(f"stopped: {veto.by} keeps vetoing ({veto.reason})")
        return outcome

    def _after_dispatch(self, outcome: Dispatched) -> None:
        """A Supervisor checkpoint when one is due (and a retrieval refresh), or a pause."""
        if self.supervisor is None:
            # Act and ReAct take no checkpoints: a pause takes effect after the step.
            self._pause_if_asked()
            return
        if not self.supervisor.due(outcome.action.get("action", ""), outcome.ok):
            return
        faults = [str(a.feedback.get("fault")) for a in self.trajectory.actions if not a.ok and a.feedback.get("fault")]
        blocks = self.trajectory.blocks
        self.checkpoint = self.supervisor.checkpoint(self.state, self.step_no, len(blocks), block_codes=[str(b.code) for b in blocks], faults=faults)
        self.emit("checkpoint", self.checkpoint)
        if self.bank is not None:
            self.experience = self._retrieve(self.state, self.step_no)
        self._pause_if_asked()

    # ------------------------------------------------------------------ start and end

    def _start(self) -> None:
        cfg, goal = self.cfg, self.cfg.goal
        self.lab.reset(seed=cfg.seed, scenario=goal.task, liquid=goal.liquid)
        inventory_list = self.lab.inventory()
        # The sample this bench hands out: the sheet's volume where it notes one (a small sample,
        # a full small beaker), so every part of the trial plans with the same sample.
        noted = next((i.get("sample_ml") for i in inventory_list if i.get("contents") == "sample" and i.get("sample_ml")), None)
        if noted is not None and goal.task in ("ph", "phec") and float(noted) != goal.sample_ml:
            self.cfg = cfg = replace(cfg, goal=replace(goal, sample_ml=float(noted)))
            goal = cfg.goal
        self.inventory = {i["id"]: i for i in inventory_list}
        self.limits = self.lab.robot_limits()
        self.emit("trial.start", {"trial_id": self.trial_id, "goal": goal.to_dict(), "goal_text": goal.text(), "task": goal.task, "method": self.method.name, "policy": self.policy.name, "seed": cfg.seed, "lab_id": cfg.lab_id, "lab_profile_id": cfg.lab_profile_id})
        if self._records_bank is not None:
            self._records_bank.record_trial(self.trial_id, goal.task, self.method.name, self.policy.name, cfg.seed, cfg.lab_id, goal.to_dict(), recording=self._recording)
        observer = Observer(inventory_list, sample_ml=goal.sample_ml, fiducials=cfg.fiducials)
        self.toolbox = ToolBox(self.inventory, sample_ml=goal.sample_ml)
        frame = self.lab.capture_rgbd()
        self.camera(frame)
        readings = self.lab.read_sensors()
        self.state = observer.initial_state(frame, readings)
        self.emit("state", self.state.to_dict())
        self.sensor(readings)
        labels = {i["reagent"]: i["label_molar"] for i in inventory_list if i.get("kind") == "station" and i.get("label_molar")}
        self.trajectory = Trajectory(self.trial_id, goal=goal, labels=labels, bench=bench_facts(self.inventory, self.state))
        self.dispatcher = Dispatcher(self, observer)
        self.experience = self._retrieve(self.state, 0)
        self.policy.reset(goal, self.method)
        self.supervisor = Supervisor(goal, every_steps=cfg.supervisor_every) if self.method.supervisor else None
        self.checkpoint: dict[str, Any] | None = None
        self.last_exception: dict[str, Any] | None = None
        self.step_no = 0

    def _end(self, finished: bool, report: str, wall0: float) -> TrialResult:
        cfg, goal, state = self.cfg, self.cfg.goal, self.state
        final = self._final(state)
        if goal.task == "pour" and final.get("balance_g") is not None:
            # The receiving beaker stands on the balance, tared empty at the start.
            final["mass_g"] = final["balance_g"]
        success = finished and goal.reached(final)
        tau = self.trajectory
        tau.state, tau.success, tau.steps, tau.notes = state, bool(success), self.step_no, list(self.toolbox.notes)
        learned = self.after.after_trial(tau, goal, cfg.lab_id) if self.after is not None else NOTHING_LEARNED
        changes = learned.changes
        self._memory_events(changes)
        result = TrialResult(
            trial_id=self.trial_id, task=goal.task, method=self.method.name, policy=self.policy.name, seed=cfg.seed, success=bool(success),
            additions=len(state.additions), gate_intercepts=len(tau.blocks), lab_time_s=round(self.lab.clock(), 2),
            wall_time_s=round(time.perf_counter() - wall0, 3), final=final, steps=self.step_no, vetoes=len(tau.vetoes),
            memory_changes=len(changes), lab_profile_id=cfg.lab_profile_id, report=report, trajectory=tau, learned=learned,
            llm=self.model_costs.to_dict() if self.model_costs.requests else None,
            assistance_requests=len(tau.assistance),
        )
        if self._records_bank is not None:
            self._records_bank.finish_trial(self.trial_id, result.success, {k: v for k, v in result.to_dict().items() if k not in ("final",)} | {"final": final}, ended_lab_s=result.lab_time_s)
        self.emit("trial.end", result.to_dict())
        return result

    @staticmethod
    def _final(state: LabState) -> dict[str, Any]:
        """Final measured values: the last reading, if nothing was added after it."""
        final: dict[str, Any] = {}
        last = state.current_reading()
        if last is not None:
            if last.ph is not None:
                final["ph"] = last.ph
            if last.ec_us_cm is not None:
                final["ec_us_cm"] = last.ec_us_cm
        if state.O.balance_g is not None:
            final["balance_g"] = state.O.balance_g
        return final

    # ------------------------------------------------------------------ parts of a step

    def _context(self) -> OperatorContext:
        cfg = self.cfg
        return OperatorContext(goal=cfg.goal, state=self.state, inventory=self.inventory, skills=[*ALL_SKILLS.values()], experience=self.experience,
                               checkpoint=self.checkpoint, last_exception=self.last_exception, history=self.trajectory.history(), step=self.step_no,
                               structured_state=self.method.structured_state, limits=self.limits, lab_id=cfg.lab_id)

    def gate(self, act: Any, state: LabState) -> gate_mod.GateVerdict:
        """Gamma(s_t, a_t) against ``state``; the verdict goes on the stream."""
        verdict = gate_mod.check(act, gate_mod.GateContext(state, self.inventory, self.limits))
        self._last_verdict = verdict.to_dict()
        self.emit("gate", self._last_verdict)
        return verdict

    def _retrieve(self, state: LabState, step: int) -> list[RetrievedExperience]:
        if self.bank is None:
            return []
        goal = self.cfg.goal
        features: dict[str, float | str] = {"task": goal.task, "lab_id": self.cfg.lab_id, **state.features()}
        if goal.target_ph is not None:
            features["target_ph"] = goal.target_ph
        hits = self.bank.retrieve(goal.task, goal.text(), features, k=self.cfg.retrieve_k, trial_id=self.trial_id, step=step)
        if sum(1 for h in hits if h.experience.kind == "safety") >= self.cfg.retrieve_k:
            # More safety records than the top K: rank them again by the bench's own facts (the
            # sample's vessel and volume: what physics-scoped records hold under) and take more,
            # since the policy checks each one's rule against the action exactly before it acts.
            bench = {**features, **bench_facts(self.inventory, state)}
            safety = self.bank.retrieve(goal.task, goal.text(), bench, k=SAFETY_K, kinds=("safety",), trial_id=self.trial_id, step=step)
            hits = [h for h in hits if h.experience.kind != "safety"] + safety
        self.trajectory.retrieved.update(dict.fromkeys(h.experience.id for h in hits))
        out = [RetrievedExperience(id=h.experience.id, kind=h.experience.kind, text=h.experience.text, payload=h.experience.payload, condition=h.experience.condition,
                                   retrieval_score=round(float(h.score), 4), record_score=h.experience.score) for h in hits]
        self.emit("retrieval", {"query": {"goal": goal.text(), "features": features}, "ids": [o.id for o in out], "scores": [o.retrieval_score for o in out],
                                 "texts": [o.text for o in out], "experience": [o.to_event() for o in out]})
        return out

    def downvote(self, proposal: Proposal, reason: str) -> None:
        """The experience behind a vetoed or corrected action was not good enough as it stands."""
        if self.bank is not None and proposal.used_experience:
            self._memory_events(self.bank.feedback(proposal.used_experience, vote=-1, reason=reason, trial_id=self.trial_id, step=self.step_no))

    def _pause_if_asked(self) -> None:
        """Wait here for ``control.resume`` when a pause was asked for (the console's pause)."""
        if not self.control.pause_at_checkpoint.is_set():
            return
        self.emit("log", {"level": "info", "message": f"paused after step {self.step_no}; waiting to be resumed", "name": "trial.pause"})
        # Resumed by ``resume``, by withdrawing the pause request, or by a stop.
        while not self.control.resume.wait(0.1):
            if self.control.stop.is_set() or not self.control.pause_at_checkpoint.is_set():
                break
        self.control.resume.clear()
        self.control.pause_at_checkpoint.clear()
        if not self.control.stop.is_set():
            self.emit("log", {"level": "info", "message": "resumed", "name": "trial.resume"})

    # ------------------------------------------------------------------ events and records
    # (public: the approval step and the dispatcher, agents.loop.decide and .dispatch, use them)

    def emit(self, type_: str, data: dict[str, Any], t_lab: float | None = None) -> None:
        """One event on the trial's stream (the step number is the stream's)."""
        self.stream.emit(type_, data, t_lab=t_lab)

    def sensor(self, readings: Any, t_lab: float | None = None) -> None:
        """A ``sensor`` event: balance (g), pH, EC (uS/cm)."""
        self.emit("sensor", {"balance_g": readings.balance_g, "balance_stable": readings.balance_stable, "ph": readings.ph, "ec_us_cm": readings.ec_us_cm}, t_lab)

    def sensor_samples(self) -> None:
        """A ``sensor`` event per reading the instruments showed since the last call, each at its
        own lab time (with ``cfg.sensor_samples`` and a lab that keeps a ``sensor_log``)."""
        log = getattr(self.lab, "sensor_log", None)
        if self.cfg.sensor_samples and log is not None:
            for readings in log():
                self.sensor(readings, readings.t_lab)

    def camera(self, frame: Any) -> None:
        """A ``camera`` event (when the trial sends them)."""
        if self.cfg.camera_events:
            self.emit("camera", camera_payload(frame))

    def record_step(self, act: Any, result: dict[str, Any], verdict: dict[str, Any] | None = None) -> None:
        """One row of the step log; ``verdict`` None: the step's last gate verdict."""
        bank = self._records_bank
        if bank is None:
            return
        verdict = self._last_verdict if verdict is None else verdict
        bank.record_step(self.trial_id, self.step_no, act if isinstance(act, dict) else {"raw": repr(act)}, verdict, result, t_lab=self.lab.clock())

    def _memory_events(self, changes: list[Any]) -> None:
        for ch in changes:
            self.emit("memory", ch.to_dict() if hasattr(ch, "to_dict") else dict(ch.__dict__))
