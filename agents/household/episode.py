"""One household episode: the inner loop on a text world, and the outer loop after it.

Per step: the Operator (offline player or LLM) proposes a command from the goal, its notes and
the retrieved experience; the gate checks it; an optional person approves, vetoes or edits it;
the world plays it; the notes are updated. Every part goes out on the one event stream
(`agents.loop.events`), which the recorder, the console and the benchmark read. After the
episode the Strategist's experience is maintained into the bank (labevolver) or the trajectory
is stored as a workflow (memp). Success@20: the task is won within `max_steps` commands.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, Sequence

from agents.household import experience as xp
from agents.household.gate import CommandGate, CommandVerdict
from agents.household.goal import HouseholdGoal, parse_goal
from agents.household.methods import HouseholdMethod
from agents.household.player import HouseholdPlayer, Proposal, SearchAdvice
from agents.household.protocol import TextWorld
from agents.household.state import TextState
from agents.household.supervisor import HouseholdSupervisor
from agents.loop.events import EventStream

#: Re-proposals after a gate block within one step; then the step is spent on "look".
MAX_REPROPOSALS = 2
#: Skill and safety records retrieved per kind (strategy: the one record of each wanted type and the prior).
SKILL_SAFETY_K = 3


class HouseholdPolicy(Protocol):
    name: str

    def begin(self, goal: HouseholdGoal, advice: SearchAdvice, context: list[str], method: HouseholdMethod) -> None: ...

    def propose(self, state: TextState, checkpoint: dict[str, Any] | None) -> Proposal: ...

    def blocked(self, verdict: CommandVerdict) -> None: ...


class PlannerPolicy:
    """The offline player behind the policy protocol."""

    name = "planner"

    def __init__(self) -> None:
        self._player: HouseholdPlayer | None = None
        self._last_block: str | None = None

    def begin(self, goal: HouseholdGoal, advice: SearchAdvice, context: list[str], method: HouseholdMethod) -> None:
        self._player = HouseholdPlayer(goal, advice)

    def propose(self, state: TextState, checkpoint: dict[str, Any] | None) -> Proposal:
        assert self._player is not None, "begin() first"
        p = self._player.propose(state)
        if self._last_block == p.command:  # do not insist on what was just refused
            p = Proposal("the gate refused that; look around", "look")
        self._last_block = None
        return p

    def blocked(self, verdict: CommandVerdict) -> None:
        self._last_block = verdict.command


Approve = Callable[[dict[str, Any]], tuple[str, str | None, str]]  # proposal -> (decision, command, reason)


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
    overhead_ms: float = 0.0  # retrieval before + maintenance after the episode
    search_order: list[str] = field(default_factory=list)  # receptacle types advised for the object
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def new_trial_id(game: str) -> str:
    return f"alf-{game[2:8]}-{uuid.uuid4().hex[:6]}"


class HouseholdEpisode:
    """Runs one game with one method; the bank (if any) is shared across a stream's episodes."""

    def __init__(self, world: TextWorld, policy: HouseholdPolicy, method: HouseholdMethod, *, bank: Any = None,
                 max_steps: int = 20, seed: int = 0, frozen: bool = False, approve: Approve | None = None,
                 subscribers: Sequence[Callable[[dict[str, Any]], None]] = (), trial_id: str | None = None):
        self.world, self.policy, self.method, self.bank = world, policy, method, bank
        self.max_steps, self.seed, self.frozen, self.approve = max_steps, seed, frozen, approve
        self.trial_id = trial_id
        self.subscribers = list(subscribers)
        self.stream: EventStream | None = None

    def run(self, game: str) -> EpisodeResult:
        t_start = time.perf_counter()
        trial_id = self.trial_id or new_trial_id(game)
        step_no = 0
        stream = self.stream = EventStream(trial_id, clock=lambda: float(step_no))
        for fn in self.subscribers:
            stream.subscribe(fn)
        view = self.world.reset(game)
        t0 = time.perf_counter()
        state = TextState(remember_contents=self.method.notes)
        state.start(view.text, tuple(view.admissible))
        goal = parse_goal(view.text)
        stream.emit("trial.start", {"trial_id": trial_id, "task": xp.TASK, "goal_text": goal.text, "goal": goal.to_dict(),
                                    "method": self.method.name, "policy": self.policy.name, "seed": self.seed, "game": game,
                                    "observation": view.text})
        bank = self.bank if self.method.learns else None
        if self.bank is not None and not self.frozen:
            self.bank.record_trial(trial_id, xp.TASK, self.method.name, self.policy.name, self.seed, game, goal.to_dict())
        hits, advice = self._retrieve(bank, goal, state, trial_id, 0)
        self.policy.begin(goal, advice, xp.context_lines(hits), self.method)
        overhead_ms = (time.perf_counter() - t0) * 1000.0
        gate = CommandGate(goal)
        supervisor = HouseholdSupervisor(goal) if self.method.supervisor else None
        checkpoint: dict[str, Any] | None = None
        record = xp.Episode(goal=goal, state=state, trial_id=trial_id)
        intercepts = retries = 0
        blocks: list[str] = []
        agent_ms: list[float] = []
        agent_cpu_ms: list[float] = []
        won = bool(view.won)
        while not won and step_no < self.max_steps:
            t_step, c_step = time.perf_counter(), time.thread_time()
            step_no += 1
            stream.step = step_no
            stream.emit("state", state.to_dict())
            for attempt in range(MAX_REPROPOSALS + 1):
                proposal = self.policy.propose(state, checkpoint)
                retries += int(getattr(proposal, "parse_retries", 0) or 0)
                stream.emit("proposal", {"intent": proposal.intent, "command": proposal.command,
                                         "raw": getattr(proposal, "raw", None), "attempt": attempt})
                verdict = gate.check(state, proposal.command)
                stream.emit("gate", verdict.to_dict())
                if verdict.allowed:
                    break
                intercepts += 1
                blocks.append(verdict.code or "")
                record.steps.append(xp.StepRecord(step_no, verdict.command, "", False, verdict.code, verdict.remedy))
                self.policy.blocked(verdict)
            else:
                verdict = CommandVerdict(True, "look")
            command = verdict.command
            decision, reason = "approve", "gate allowed; no approval asked"
            if self.approve is not None:
                decision, edited, reason = self.approve({"command": command, "intent": proposal.intent, "verdict": verdict.to_dict(),
                                                         "retrieved": xp.summary_of(hits)})
                if decision == "edit" and edited:
                    edited_verdict = gate.check(state, edited)
                    stream.emit("gate", edited_verdict.to_dict())
                    command = edited_verdict.command if edited_verdict.allowed else "look"
                elif decision == "veto":
                    command = "look"
            stream.emit("decision", {"decision": decision, "by": "human" if self.approve else "gate", "reason": reason,
                                     "command": command})
            t_world, c_world = time.perf_counter(), time.thread_time()
            view = self.world.step(command)
            world_s, world_cpu_s = time.perf_counter() - t_world, time.thread_time() - c_world
            state.update(command, view.text, tuple(view.admissible), tuple(view.inventory))
            won = bool(view.won)
            ok = not view.text.startswith("Nothing happens")
            stream.emit("dispatch", {"command": command, "ok": ok, "observation": view.text, "won": won,
                                     "inventory": list(view.inventory), "world_ms": round(world_s * 1000.0, 3)})
            record.steps.append(xp.StepRecord(step_no, command, view.text, True))
            if self.bank is not None and not self.frozen:
                self.bank.record_step(trial_id, step_no, {"action": command.split(" ", 1)[0], "command": command},
                                      verdict.to_dict(), {"ok": ok, "won": won}, float(step_no))
            if supervisor is not None and supervisor.due(won):
                checkpoint = supervisor.checkpoint(state, step_no, blocks)
                stream.emit("checkpoint", checkpoint)
            agent_ms.append((time.perf_counter() - t_step - world_s) * 1000.0)
            agent_cpu_ms.append((time.thread_time() - c_step - world_cpu_s) * 1000.0)
        record.won = won
        t_after = time.perf_counter()
        changes = self._learn(record, advice, won, trial_id) if self.bank is not None and not self.frozen else []
        for ch in changes:
            stream.emit("memory", ch.to_dict())
        if self.bank is not None and not self.frozen:
            self.bank.finish_trial(trial_id, won, {"steps": step_no, "gate_intercepts": intercepts}, float(step_no))
        overhead_ms += (time.perf_counter() - t_after) * 1000.0
        result = EpisodeResult(trial_id, game, goal.to_dict(), won, step_no, intercepts, retries, advice.used_ids(), len(changes),
                               agent_ms, agent_cpu_ms, overhead_ms, advice.ranked(goal.obj), time.perf_counter() - t_start)
        stream.emit("trial.end", {"trial_id": trial_id, "success": won, "steps": step_no, "gate_intercepts": intercepts,
                                  "parse_retries": retries, "used": result.used, "memory_changes": len(changes),
                                  "additions": 0, "lab_time_s": float(step_no), "wall_s": round(result.wall_s, 3)})
        return result

    def _retrieve(self, bank: Any, goal: HouseholdGoal, state: TextState, trial_id: str, step: int) -> tuple[list[Any], SearchAdvice]:
        if bank is None:
            return [], SearchAdvice()
        feats = xp.features(goal, state)
        log = not self.frozen
        queries: list[tuple[str, dict[str, str], int, list[str] | None]]
        if self.method.memory == "memp":
            queries = [(goal.text, feats, 3, ["skill"])]
        else:  # skill and safety by the task; strategy by each wanted object, and the prior
            queries = [(goal.text, feats, SKILL_SAFETY_K, ["skill", "safety"])]
            queries += [(f"find a {t}", {"object": t}, 3, ["strategy"]) for t in [*xp.wanted_types(goal), xp.ANY]]  # k=3: filtered to that type below
        hits: list[Any] = []
        seen: set[str] = set()
        for text, q, k, kinds in queries:
            for h in bank.retrieve(xp.TASK, text, q, k=k, kinds=kinds, trial_id=trial_id, step=step, log=log):
                obj = q.get("object") if kinds == ["strategy"] else None
                if h.experience.id in seen or (obj is not None and h.experience.payload.get("object") != obj):
                    continue  # a strategy query keeps only the records of the object it asked for
                seen.add(h.experience.id)
                hits.append(h)
        advice = xp.advice_from(goal, hits)
        assert self.stream is not None
        self.stream.emit("retrieval", {"query": {"goal_text": goal.text, "features": feats}, "ids": [h.experience.id for h in hits],
                                       "scores": [round(h.score, 4) for h in hits], "texts": [h.experience.text for h in hits],
                                       "search_order": advice.to_dict()})
        return hits, advice

    def _learn(self, record: xp.Episode, advice: SearchAdvice, won: bool, trial_id: str) -> list[Any]:
        if self.method.memory == "labevolver":
            return self.bank.maintain(xp.extract(record, strategy_payloads(self.bank)), xp.credit(record, advice), won, trial_id)
        if self.method.memory == "memp":
            self.bank.add_many([xp.memp_workflow(record)], reason=f"memp workflow of {trial_id}")
            return []
        return []


def strategy_payloads(bank: Any) -> dict[str, dict[str, Any]]:
    """The payloads of the bank's strategy records now, by object type (the Strategist adds an
    episode's counts to them). Read through the retrieval index (`bank.sql` would snapshot the
    whole bank to a file first)."""
    hits = bank.retrieve(xp.TASK, "find an object", {}, k=100_000, kinds=["strategy"], log=False)
    out: dict[str, dict[str, Any]] = {}
    for h in sorted(hits, key=lambda h: h.experience.id):
        payload = h.experience.payload
        if payload.get("object") and "_looked" in payload:
            out.setdefault(payload["object"], dict(payload))
    return out
