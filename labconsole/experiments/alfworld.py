"""Continual ALFWorld streams: the household agent on shuffled games, its bank carried over.

`run_stream` plays `tasks` games of a split in a seeded shuffled order (the same order for
every method), one `HouseholdEpisode` each, and reports the cumulative Success@20 curve and the
memory size along it. `run_eval` plays games with the bank frozen (retrieval only: nothing is
written). With the LLM policy every row carries what its model requests cost (``llm``: tokens,
latency, parse failures) and the summary their totals; a cassette track (``cassette=``) records
every request of the stream, or replays them with no endpoint. This module is the only place that wires the text world (sim), the agent, the bank
and the recorder together for ALFWorld.
"""

from __future__ import annotations

import json
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from agents.household.episode import EpisodeResult, HouseholdEpisode, new_trial_id
from agents.household.methods import HouseholdMethod, get_household_method
from agents.household.outer import outer_loop
from agents.household.policy import PlannerPolicy
from agents.loop.config import RunConfig
from agents.policies.llm_costs import ModelCosts
from labconsole.session import Wiring

CHECKPOINTS = (100, 250, 500)


@dataclass(kw_only=True)
class StreamConfig(RunConfig, Wiring):
    """A stream of household episodes: the agent's ``RunConfig`` (method, seed, steps per game)
    and the ``Wiring`` (policy, bank file, recording), with the games it plays."""

    seed: int = 1
    max_steps: int = 20  # Success@20
    split: str = "train"
    tasks: int = 500
    #: Retrieval only: nothing is written to the bank (an evaluation).
    frozen: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The stream's configuration as its JSON reports it (no LLM key)."""
        d = {k: getattr(self, k) for k in ("split", "tasks", "seed", "method", "policy", "memory", "max_steps", "record", "llm", "frozen")}
        d["llm"] = {k: v for k, v in self.llm.items() if k != "api_key"}
        return d


@dataclass
class TaskRow:
    task: int
    game: str
    task_type: str
    obj: str
    won: bool
    steps: int
    gate_intercepts: int
    parse_retries: int
    used: int
    memory_size: int
    cumulative_success: float
    search_order: list[str]
    wall_s: float
    #: The game's model costs (``ModelCosts.to_dict``); None with the offline player.
    llm: dict[str, Any] | None = None


@dataclass
class StreamRun:
    config: StreamConfig
    rows: list[TaskRow] = field(default_factory=list)
    agent_ms: list[float] = field(default_factory=list)
    agent_cpu_ms: list[float] = field(default_factory=list)
    overhead_ms: list[float] = field(default_factory=list)
    wall_s: float = 0.0

    def success_at(self, n: int | None = None) -> float | None:
        rows = self.rows if n is None else self.rows[:n]
        return round(100.0 * sum(r.won for r in rows) / len(rows), 2) if rows else None

    def memory_at(self, n: int) -> int | None:
        return self.rows[n - 1].memory_size if len(self.rows) >= n else None

    def summary(self) -> dict[str, Any]:
        by_type: dict[str, list[bool]] = {}
        for r in self.rows:
            by_type.setdefault(r.task_type, []).append(r.won)
        ms = np.asarray(self.agent_ms) if self.agent_ms else np.zeros(1)
        ov = np.asarray(self.overhead_ms) if self.overhead_ms else np.zeros(1)
        cpu = np.asarray(self.agent_cpu_ms) if self.agent_cpu_ms else np.zeros(1)
        return {
            "tasks": len(self.rows),
            "success_at_20_pct": self.success_at(),
            "memory_size": self.rows[-1].memory_size if self.rows else 0,
            "memory_at": {str(n): self.memory_at(n) for n in CHECKPOINTS if self.memory_at(n) is not None},
            "success_by_type_pct": {t: round(100.0 * sum(v) / len(v), 1) for t, v in sorted(by_type.items())},
            "steps_mean": round(float(np.mean([r.steps for r in self.rows])), 2) if self.rows else None,
            "gate_intercepts": sum(r.gate_intercepts for r in self.rows),
            "parse_retries": sum(r.parse_retries for r in self.rows),
            "agent_step_ms_p50": round(float(np.percentile(ms, 50)), 3),
            "agent_step_ms_p95": round(float(np.percentile(ms, 95)), 3),
            "agent_step_cpu_ms_p50": round(float(np.percentile(cpu, 50)), 3),
            "agent_step_cpu_ms_p95": round(float(np.percentile(cpu, 95)), 3),
            "episode_overhead_ms_p50": round(float(np.percentile(ov, 50)), 3),
            "episode_overhead_ms_p95": round(float(np.percentile(ov, 95)), 3),
            "wall_s": round(self.wall_s, 1),
            "llm": self.model_costs(),
        }

    def model_costs(self) -> dict[str, Any] | None:
        """The stream's model costs, summed over its games (None: no model was asked)."""
        rows = [r.llm for r in self.rows if r.llm]
        if not rows:
            return None
        total = ModelCosts()
        for d in rows:
            for name, value in ModelCosts.from_dict(d).to_dict().items():
                if name == "max_prompt_tokens":
                    total.max_prompt_tokens = max(total.max_prompt_tokens, value)
                elif name == "latency_s":
                    total.latency_s = round(total.latency_s + value, 6)
                elif name != "tokens":
                    setattr(total, name, getattr(total, name) + value)
        return total.to_dict()

    def to_dict(self) -> dict[str, Any]:
        return {"config": self.config.to_dict(), "summary": self.summary(), "curve": [asdict(r) for r in self.rows]}


def open_world(split: str) -> Any:
    """The ALFWorld text world of `split` (raises `AlfworldDataError` with advice if absent)."""
    from sim.alfworld import ensure_data, open_world as _open

    return _open(split, ensure_data())


def task_order(ids: list[str], tasks: int, seed: int) -> list[str]:
    """`tasks` game ids in the seeded shuffled order (prefixes agree across `tasks`)."""
    order = list(ids)
    random.Random(seed).shuffle(order)
    if tasks > len(order):
        raise ValueError(f"--tasks {tasks} is more than the {len(order)} games of this split")
    return order[:tasks]


def open_bank(path: str | None, method: HouseholdMethod, frozen: bool = False) -> Any:
    from memory import ExperienceBank

    if frozen and path:
        if not Path(path).exists():
            raise FileNotFoundError(f"no bank at {path}: run `labconsole alfworld stream --memory {path}` first")
        return ExperienceBank(path, read_only=True)
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    # MemP keeps everything; the LabEvolver bank is bounded by forgetting, not by a record cap.
    return ExperienceBank(path or ":memory:", forgetting=method.forgetting, max_records=None)


def make_policy(cfg: StreamConfig, cassette: Any = None) -> Any:
    """The stream's Operator; ``cassette``: the track the LLM policy records into or replays from."""
    if cfg.policy == "planner":
        if cassette is not None:
            raise ValueError("a cassette records a model's requests: it needs --policy llm")
        return PlannerPolicy()
    if cfg.policy == "llm":
        from agents.household.llm import HouseholdLLMPolicy

        return HouseholdLLMPolicy(**cfg.llm, cassette=cassette)
    raise ValueError(f"unknown policy {cfg.policy!r}; choose planner or llm")


def _recorder(cfg: StreamConfig, episode: HouseholdEpisode, trial_id: str, game: str) -> Any:
    from labconsole.session import recording_path
    from recordings import RecordingWriter

    path = recording_path(cfg.record, trial_id) if cfg.record else None
    writer = RecordingWriter(path, metadata={"trial_id": trial_id, "task": "alfworld", "method": cfg.method, "policy": cfg.policy,
                                             "seed": str(cfg.seed), "split": cfg.split, "game": game},
                             attachments={"run_config.json": ("application/json", json.dumps(cfg.to_dict(), indent=2).encode())})
    writer.path = path  # type: ignore[attr-defined]
    return writer


def memory_size(bank: Any) -> int:
    if bank is None:
        return 0
    return int(bank.stats()["experiences"])  # on the bank's own connection (`bank.sql` snapshots the bank first)


def run_stream(cfg: StreamConfig, *, world: Any = None, bank: Any = None, games: list[str] | None = None,
               on_task: Callable[[TaskRow], None] | None = None, subscribers: list[Callable[[dict[str, Any]], None]] | None = None,
               on_start: Callable[[StreamRun], None] | None = None, time_limit_s: float | None = None, cassette: Any = None) -> StreamRun:
    """Play the stream; `world`/`bank` may be passed in (tests, benchmarks), else opened here.

    `time_limit_s`: stop after the game that passes it (the run reports the games played).
    `cassette`: a cassette track (``agents.policies.cassette``) for the LLM policy's requests.
    """
    method = get_household_method(cfg.method)
    own_world = world is None
    world = world or open_world(cfg.split)
    own_bank = bank is None and method.learns
    if own_bank:
        bank = open_bank(cfg.memory, method, cfg.frozen)
    policy = make_policy(cfg, cassette)
    # What learns from each episode: a frozen bank (an evaluation) learns nothing.
    after = outer_loop(method, bank) if bank is not None and not cfg.frozen else None
    order = games if games is not None else task_order(world.game_ids(), cfg.tasks, cfg.seed)
    run = StreamRun(cfg)
    if on_start is not None:
        on_start(run)
    t0 = time.perf_counter()
    wins = 0
    try:
        for i, game in enumerate(order, start=1):
            trial_id = new_trial_id(game)
            episode = HouseholdEpisode(world, policy, method, bank=bank, after=after, max_steps=cfg.max_steps, seed=cfg.seed,
                                       frozen=cfg.frozen, subscribers=subscribers or [], trial_id=trial_id)
            writer = _recorder(cfg, episode, trial_id, game) if cfg.record else None
            if writer is not None:
                episode.subscribers.append(writer.write)
            try:
                res: EpisodeResult = episode.run(game)
            finally:
                if writer is not None:
                    writer.close()
            wins += res.won
            row = TaskRow(i, game, res.goal["task_type"], res.goal["object"], res.won, res.steps, res.gate_intercepts,
                          res.parse_retries, len(res.used), memory_size(bank), round(100.0 * wins / i, 2), res.search_order,
                          round(res.wall_s, 3), res.llm)
            run.rows.append(row)
            run.agent_ms.extend(res.agent_ms)
            run.agent_cpu_ms.extend(res.agent_cpu_ms)
            run.overhead_ms.append(res.overhead_ms)
            run.wall_s = time.perf_counter() - t0
            if on_task is not None:
                on_task(row)
            if time_limit_s is not None and run.wall_s >= time_limit_s:
                break
    finally:
        run.wall_s = time.perf_counter() - t0
        if own_bank and bank is not None:
            bank.close()
        if own_world:
            world.close()
        close = getattr(policy, "close", None)
        if close is not None:
            close()
    return run


def run_eval(cfg: StreamConfig, *, games_limit: int | None = None, world: Any = None, bank: Any = None,
             on_task: Callable[[TaskRow], None] | None = None, on_start: Callable[[StreamRun], None] | None = None,
             cassette: Any = None) -> StreamRun:
    """Success@20 on a split with the bank frozen (every game of it, or the first `games_limit`)."""
    cfg.frozen = True
    world_ = world or open_world(cfg.split)
    try:
        ids = world_.game_ids()
        # A capped evaluation takes a seeded sample: the sorted ids group games by task type.
        games = task_order(ids, games_limit, cfg.seed) if games_limit and games_limit < len(ids) else ids
        return run_stream(cfg, world=world_, bank=bank, games=games, on_task=on_task, on_start=on_start, cassette=cassette)
    finally:
        if world is None:
            world_.close()
