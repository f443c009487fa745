"""One household episode: the trial loop's skeleton on a text world.

``run()`` steps until the game is won or ``max_steps`` commands were played, then hands the
episode's record to what runs after a trial (``agents.loop.after.AfterTrial``, built by the
caller: the outer loop for labevolver, MemP's workflow store, or nothing). ``step()`` plays one
command: the Operator (offline player or LLM) proposes it from the goal, its notes and the
retrieved experience; the gate checks it (a block goes back to the Operator, at most
``MAX_REPROPOSALS`` times); the approver, when there is one, approves, vetoes or edits it; the
world plays it; the notes are updated; the Supervisor checkpoints. What each part comes to is
one of the trial loop's outcome types (``agents.loop.outcomes``), settled in one place
(``_settle``). Every part goes out on the one event stream (``agents.loop.events``), which the
recorder, the console and the benchmark read. Success@20: the task is won within ``max_steps``.

Unlike a lab step, a household step always plays a command: one that the gate kept refusing,
that the approver vetoed or whose approval did not bind, or a person's edit the gate refused,
is replaced by ``look`` (the step is spent looking around), as a player's turn would be.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from agents.household import experience as xp
from agents.household.gate import CommandGate, CommandVerdict
from agents.household.goal import parse_goal
from agents.household.methods import HouseholdMethod
from agents.household.player import Proposal, SearchAdvice
from agents.household.policy import HouseholdPolicy
from agents.household.protocol import TextWorld
from agents.household.state import TextState
from agents.household.supervisor import HouseholdSupervisor
from agents.loop.after import AfterTrial, Learned
from agents.loop.events import EventStream
from agents.loop.outcomes import Blocked, Dispatched, Finished, Outcome, Refused, Vetoed
from agents.loop.trajectory import Block, Veto
from agents.policies.llm_costs import ModelCosts
from agents.safety.approval import Approver, Decision, action_hash

#: Re-proposals after a gate block within one step; then the step is spent on "look".
MAX_REPROPOSALS = 2
#: Skill and safety records retrieved per kind (strategy: the one record of each wanted type and the prior).
SKILL_SAFETY_K = 3
#: What a refused command is replaced by.
LOOK = "look"


def command_action(command: str) -> dict[str, str]:
    """A text command as an action: what the approver decides on and the step log holds."""
    return {"action": command.split(" ", 1)[0], "command": command}


@dataclass
class EpisodeResult:
    trial_id: str
    game: str
    goal: dict[str, str]
    won: bool
    steps: int
    gate_intercepts: int
    parse_retries: int
    used: list[str]
    memory_changes: int
    agent_ms: list[float] = field(default_factory=list)  # per step, wall time, without the world's step
    agent_cpu_ms: list[float] = field(default_factory=list)  # the same in this thread's CPU time (robust to a busy machine)
    overhead_ms: float = 0.0  # retrieval before + what ran after the episode
    search_order: list[str] = field(default_factory=list)  # receptacle types advised for the object
    wall_s: float = 0.0
    #: What the episode's model requests cost (``ModelCosts.to_dict``); None: no model asked.
    llm: dict[str, Any] | None = None
    #: What happened (the episode's record) and what was learned from it (None: nothing ran after).
    trajectory: xp.Episode | None = None
    learned: Learned | None = None

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k not in ("trajectory", "learned")}


def new_trial_id(game: str) -> str:
    return f"alf-{game[2:8]}-{uuid.uuid4().hex[:6]}"


class HouseholdEpisode:
    """One game with one method: ``run()`` once. The bank (if any) is shared across a stream's
    episodes; every collaborator comes in built.

    Args:
        bank: retrieval for methods that learn, and the trial and step log unless ``frozen``.
        after: what learns from the finished episode; None: nothing does.
        approver: decides each gated command before it is played; None: the gate's word is final.
        frozen: the bank is read-only (an evaluation): retrieval is not logged, nothing written.
    """

    def __init__(self, world: TextWorld, policy: HouseholdPolicy, method: HouseholdMethod, *, bank: Any = None,
                 after: AfterTrial | None = None, approver: Approver | None = None, max_steps: int = 20, seed: int = 0,
                 frozen: bool = False, subscribers: Sequence[Callable[[dict[str, Any]], None]] = (), trial_id: str | None = None):
        if frozen and after is not None:
            raise ValueError("a frozen episode writes nothing to its bank: pass after=None")
        self.world, self.policy, self.method, self.bank = world, policy, method, bank
        self.after, self.approver = after, approver
        self.max_steps, self.seed, self.frozen = max_steps, seed, frozen
        self.trial_id = trial_id
        self.subscribers = list(subscribers)
        self.step_no = 0

    # ------------------------------------------------------------------ the loop

    def run(self, game: str) -> EpisodeResult:
        """Play ``game`` until it is won or ``max_steps`` commands were played; then learn."""
        self._start(game)
        end: Finished | None = Finished("won before the first command") if self.view.won else None
        while end is None and self.step_no < self.max_steps:
            outcome = self.step()
            if isinstance(outcome, Finished):
                end = outcome
        return self._end(game, won=end is not None)

    def step(self) -> Outcome:
        """Propose and gate, decide, play: one command in the world; ``Finished`` when it won."""
        t_step, c_step = time.perf_counter(), time.thread_time()
        self.step_no += 1
        self.stream.step = self.step_no
        self.stream.emit("state", self.state.to_dict())
        proposal = self._propose()
        outcome = self._settle(self._play(self._decide(proposal)))
        self.agent_ms.append((time.perf_counter() - t_step - self._world_s) * 1000.0)
        self.agent_cpu_ms.append((time.thread_time() - c_step - self._world_cpu_s) * 1000.0)
        return outcome

    def _propose(self) -> Proposal:
        """A proposal the gate allowed (``self.verdict``); each block is settled and goes back to
        the policy, and after ``MAX_REPROPOSALS`` re-proposals the step looks around."""
        for attempt in range(MAX_REPROPOSALS + 1):
            proposal = self.policy.propose(self.state, self.checkpoint)
            self.parse_retries += int(getattr(proposal, "parse_retries", 0) or 0)
            self.stream.emit("proposal", {"intent": proposal.intent, "command": proposal.command,
                                          "raw": getattr(proposal, "raw", None), "attempt": attempt})
            self.verdict = self._gate(proposal.command)
            if self.verdict.allowed:
                return proposal
            self._settle(self._blocked(self.verdict))
        self.verdict = CommandVerdict(True, LOOK)
        return proposal

    def _decide(self, proposal: Proposal) -> str:
        """The command to play: the gated one, as the approver decided."""
        command = self.verdict.command
        if self.approver is None:
            self._decision_event("approve", "gate", "gate allowed; no approval asked", command)
            return command
        act = command_action(command)
        context = {"step": self.step_no, "intent": proposal.intent, "verdict": self.verdict.to_dict(), "retrieved": xp.summary_of(self.hits)}
        decision = self.approver.decide(dict(act), context)  # a copy: what the approver does to it changes nothing
        refused = self._refusal(decision, act)
        if refused is not None:
            self._settle(refused)
            command = LOOK
        elif decision.kind == "edit":
            verdict = self._gate(decision.action["command"])
            if not verdict.allowed:
                self._settle(self._blocked(verdict, edited=True))
            command = verdict.command if verdict.allowed else LOOK
        self._decision_event(decision.kind, decision.by, decision.reason, command, refused)
        return command

    def _refusal(self, decision: Decision, act: dict[str, str]) -> Vetoed | Refused | None:
        """A veto, or an approval that does not bind to one command; None: play what it approved."""
        if decision.kind == "veto":
            return Vetoed(Veto(self.step_no, act["action"], decision.reason, decision.by), act)
        if decision.kind not in ("approve", "edit"):
            return Refused("approval.bad_decision", f"unknown decision {decision.kind!r}: nothing was played", "approve, veto or edit", act)
        approved = decision.action if decision.kind == "edit" else act
        if decision.kind == "edit" and not (isinstance(approved, dict) and isinstance(approved.get("command"), str) and approved["command"].strip()):
            return Refused("approval.bad_edit", "the edit names no command: nothing was played", 'edit it into {"command": "go to ..."}', approved)
        if decision.action_hash != action_hash(approved):
            return Refused("approval.mismatch", f"the decision approves another command (hash {decision.action_hash}): nothing was played",
                           "approve the command as proposed, or edit it", approved)
        return None

    def _play(self, command: str) -> Dispatched:
        """Play ``command`` in the world and fold what came back into the notes."""
        t_world, c_world = time.perf_counter(), time.thread_time()
        view = self.view = self.world.step(command)
        self._world_s, self._world_cpu_s = time.perf_counter() - t_world, time.thread_time() - c_world
        self.state.update(command, view.text, tuple(view.admissible), tuple(view.inventory))
        ok = not view.text.startswith("Nothing happens")
        feedback = {"observation": view.text, "won": bool(view.won), "inventory": list(view.inventory),
                    "world_ms": round(self._world_s * 1000.0, 3)}
        self.stream.emit("dispatch", {"command": command, "ok": ok, **feedback})
        return Dispatched(command_action(command), ok, feedback)

    def _settle(self, outcome: Outcome) -> Outcome:
        """Record an outcome and feed it back to the policy; the one place that does."""
        if isinstance(outcome, Blocked) and not outcome.flags.get("edited"):
            # (A person's edit the gate refused is not the agent's block: no intercept, no lesson.)
            self.blocks.append(outcome.block)
            self.record.steps.append(xp.StepRecord(self.step_no, outcome.action["command"], "", False, outcome.block.code, outcome.block.remedy))
            self.policy.blocked(outcome)
        elif isinstance(outcome, Dispatched):
            command, won = outcome.action["command"], outcome.feedback["won"]
            self.record.steps.append(xp.StepRecord(self.step_no, command, outcome.feedback["observation"], True))
            if self.bank is not None and not self.frozen:
                self.bank.record_step(self.trial_id, self.step_no, dict(outcome.action), self.verdict.to_dict(),
                                      {"ok": outcome.ok, "won": won}, float(self.step_no))
            if self.supervisor is not None and self.supervisor.due(won):
                self.checkpoint = self.supervisor.checkpoint(self.state, self.step_no, [b.code or "" for b in self.blocks])
                self.stream.emit("checkpoint", self.checkpoint)
            if won:
                return Finished(f"won in {self.step_no} commands")
        return outcome

    # ------------------------------------------------------------------ start and end

    def _start(self, game: str) -> None:
        self._t_start = time.perf_counter()
        if self.trial_id is None:
            self.trial_id = new_trial_id(game)
        self.step_no = 0
        self.stream = EventStream(self.trial_id, clock=lambda: float(self.step_no))
        for fn in self.subscribers:
            self.stream.subscribe(fn)
        # A policy that asks a model puts each request on this episode's stream (an ``llm`` event).
        if hasattr(self.policy, "bind_events"):
            self.policy.bind_events(self.stream.emit)
        self.model_costs = ModelCosts()
        self.stream.subscribe(self.model_costs)
        view = self.view = self.world.reset(game)
        t0 = time.perf_counter()
        self.state = TextState(remember_contents=self.method.notes)
        self.state.start(view.text, tuple(view.admissible))
        goal = self.goal = parse_goal(view.text)
        self.stream.emit("trial.start", {"trial_id": self.trial_id, "task": xp.TASK, "goal_text": goal.text, "goal": goal.to_dict(),
                                         "method": self.method.name, "policy": self.policy.name, "seed": self.seed, "game": game,
                                         "observation": view.text})
        if self.bank is not None and not self.frozen:
            self.bank.record_trial(self.trial_id, xp.TASK, self.method.name, self.policy.name, self.seed, game, goal.to_dict())
        self.hits, self.advice = self._retrieve(step=0)
        self.policy.begin(goal, self.advice, xp.context_lines(self.hits), self.method)
        self.overhead_ms = (time.perf_counter() - t0) * 1000.0
        self.gate = CommandGate(goal)
        self.supervisor = HouseholdSupervisor(goal) if self.method.supervisor else None
        self.checkpoint: dict[str, Any] | None = None
        self.record = xp.Episode(goal=goal, state=self.state, trial_id=self.trial_id, advice=self.advice)
        self.blocks: list[Block] = []
        self.parse_retries = 0
        self.agent_ms: list[float] = []
        self.agent_cpu_ms: list[float] = []

    def _end(self, game: str, won: bool) -> EpisodeResult:
        self.record.won = won
        t_after = time.perf_counter()
        learned = self.after.after_trial(self.record, self.goal, game) if self.after is not None else None
        changes = learned.changes if learned is not None else []
        for ch in changes:
            self.stream.emit("memory", ch.to_dict())
        llm = self.model_costs.to_dict() if self.model_costs.requests else None
        if self.bank is not None and not self.frozen:
            metrics: dict[str, Any] = {"steps": self.step_no, "gate_intercepts": len(self.blocks)}
            if llm is not None:
                metrics["llm"] = llm  # the bank's model_costs view reads it
            self.bank.finish_trial(self.trial_id, won, metrics, float(self.step_no))
        self.overhead_ms += (time.perf_counter() - t_after) * 1000.0
        result = EpisodeResult(self.trial_id, game, self.goal.to_dict(), won, self.step_no, len(self.blocks), self.parse_retries,
                               self.advice.used_ids(), len(changes), self.agent_ms, self.agent_cpu_ms, self.overhead_ms,
                               self.advice.ranked(self.goal.obj), time.perf_counter() - self._t_start,
                               llm, self.record, learned)
        self.stream.emit("trial.end", {"trial_id": self.trial_id, "success": won, "steps": self.step_no, "gate_intercepts": len(self.blocks),
                                       "parse_retries": self.parse_retries, "used": result.used, "memory_changes": len(changes),
                                       "additions": 0, "lab_time_s": float(self.step_no), "wall_s": round(result.wall_s, 3),
                                       "llm": result.llm})
        return result

    # ------------------------------------------------------------------ parts of a step

    def _gate(self, command: str) -> CommandVerdict:
        """Gamma(s_t, a_t) on ``command``; the verdict goes on the stream."""
        verdict = self.gate.check(self.state, command)
        self.stream.emit("gate", verdict.to_dict())
        return verdict

    def _blocked(self, verdict: CommandVerdict, edited: bool = False) -> Blocked:
        act = command_action(verdict.command)
        return Blocked(Block.of(verdict.to_dict(), act, self.step_no), act, {"edited": True} if edited else {})

    def _decision_event(self, kind: str, by: str, reason: str, command: str, refused: Vetoed | Refused | None = None) -> None:
        data: dict[str, Any] = {"decision": kind, "by": by, "reason": reason, "command": command}
        if isinstance(refused, Refused):
            data["refused"] = refused.to_dict()
        self.stream.emit("decision", data)

    def _retrieve(self, step: int) -> tuple[list[Any], SearchAdvice]:
        if self.bank is None or not self.method.learns:
            return [], SearchAdvice()
        goal, feats = self.goal, xp.features(self.goal, self.state)
        queries: list[tuple[str, dict[str, str], int, list[str] | None]]
        if self.method.memory == "memp":
            queries = [(goal.text, feats, 3, ["skill"])]
        else:  # skill and safety by the task; strategy by each wanted object, and the prior
            queries = [(goal.text, feats, SKILL_SAFETY_K, ["skill", "safety"])]
            queries += [(f"find a {t}", {"object": t}, 3, ["strategy"]) for t in [*xp.wanted_types(goal), xp.ANY]]  # k=3: filtered to that type below
        hits: list[Any] = []
        seen: set[str] = set()
        for text, q, k, kinds in queries:
            for h in self.bank.retrieve(xp.TASK, text, q, k=k, kinds=kinds, trial_id=self.trial_id, step=step, log=not self.frozen):
                obj = q.get("object") if kinds == ["strategy"] else None
                if h.experience.id in seen or (obj is not None and h.experience.payload.get("object") != obj):
                    continue  # a strategy query keeps only the records of the object it asked for
                seen.add(h.experience.id)
                hits.append(h)
        advice = xp.advice_from(goal, hits)
        self.stream.emit("retrieval", {"query": {"goal_text": goal.text, "features": feats}, "ids": [h.experience.id for h in hits],
                                       "scores": [round(h.score, 4) for h in hits], "texts": [h.experience.text for h in hits],
                                       "search_order": advice.to_dict()})
        return hits, advice
