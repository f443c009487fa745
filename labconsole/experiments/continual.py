"""Continual runs: N trials of one lab, the outer evolution loop turning between them.

``run_evolution`` is what ``labconsole evolve`` and the ``evolve`` / ``memory_growth`` benchmarks
call. Each trial gets its goal and starting state from the run seed and the trial number (so
two methods see exactly the same sequence of goals, samples and bottles), runs through the
ordinary trial loop (``labconsole.session.run_trial``), and leaves one row of the learning curve:
success, additions, gate intercepts, lab time, memory size, and what the hidden lab did (a new
bottle), which only the benchmark knows.

Two labs can run it: the MuJoCo bench (``sim.Lab``, ~10-30 s of wall time per pH trial) and the
chemistry bench (``sim.benches.chemistry``: same hidden profile and chemistry, no robot
physics, ~1 s per trial). Every result says which one produced it.
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable, Iterator

import numpy as np

from agents.evolution.llm_strategist import LLMStrategist
from agents.evolution.strategist import Strategist
from agents.goals import Goal
from labconsole.experiments.rows import trial_row
from labconsole.outputs import open_append
from labconsole.session import Bench, RunSpec, Session, goal_for, run_trial
from labconsole.session import open_bank as session_bank
from labconsole.session import open_lab as session_lab

if TYPE_CHECKING:
    from agents.loop.trial import TrialResult
    from agents.policies.cassette import Track
    from memory import ExperienceBank

LABS = ("mujoco", "chemistry")
#: Targets a pH trial draws from (acid for the first three, base for the last).
DEFAULT_TARGETS = (4.5, 5.0, 5.5, 8.5)
#: The sample's share of phosphate as HPO4-- is drawn in this range each trial (initial pH
#: ~6.3 to ~7.9 for a 1 mM phosphate sample); its total phosphate stays the lab's.
BASIC_FRACTION_RANGE = (0.1, 0.85)


@dataclass(kw_only=True)
class EvolveConfig(RunSpec):
    """One continual run (what ``labconsole evolve`` parses its flags into).

    It extends the trial spec every trial runs (``RunSpec``: method, policy, lab id and hidden
    profile, bank file, recording, LLM endpoint, max steps, and the goal template: task,
    tolerances, EC target) with the plan of the run. ``seed`` is the run seed: each trial's own
    seed and goal target follow from it and the trial number (:func:`trial_spec`).
    :meth:`for_task` builds one from a task and its goal values, as the CLI's flags give them.
    """

    goal: Goal = field(default_factory=lambda: goal_for("ph"))
    camera_events: bool = False  # a stream's trials send no camera frames
    trials: int = 20
    #: Number of the first trial: a method without memory run on trials 81..100 sees exactly
    #: what a full run's last 20 trials see (with no drift); a method with memory does not.
    first_trial: int = 1
    lab: str = "mujoco"
    #: A new bottle every K trials (0: never); which bottle is the hidden profile's choice.
    new_bottle_every: int = 0
    #: Target pH values a trial draws from.
    targets: tuple[float, ...] = DEFAULT_TARGETS
    #: Every trial at the goal's target pH (``--target``) instead of one drawn from ``targets``.
    fixed_target: bool = False
    #: Draw the sample's buffer ratio per trial (varying starting pH); off: the lab's own sample.
    vary_sample: bool = True
    forgetting: bool = True
    max_records: int | None = 5000
    strategist: str = "deterministic"
    #: Where to write the extracted-experience stream (JSON lines) for replays.
    stream: str | None = None
    #: Lab conditions met in turn, one per trial (each composed, on top of ``variants``): trial
    #: n meets turn ``(n - 1 + turn_offset) % len``; a fleet gives each lab its own offset, so
    #: each condition is met first by one lab and later by the others. Empty: every trial the same.
    variant_turns: tuple[tuple[str, ...], ...] = ()
    turn_offset: int = 0

    def turn(self, n: int) -> tuple[str, ...]:
        """The lab conditions of trial ``n``: ``variants`` and this trial's turn."""
        if not self.variant_turns:
            return tuple(self.variants)
        return (*self.variants, *self.variant_turns[(n - 1 + self.turn_offset) % len(self.variant_turns)])

    @classmethod
    def for_task(cls, task: str = "ph", *, target: float | None = None, tolerance: float = 0.2, target_ec: float | None = None,
                 **plan: Any) -> "EvolveConfig":
        """A run of ``task``; ``target`` fixes the target pH of every trial (None: drawn from ``targets``)."""
        return cls(goal=goal_for(task, target=target, tolerance=tolerance, target_ec=target_ec), fixed_target=target is not None, **plan)

    @property
    def task(self) -> str:
        return self.goal.task

    @property
    def target(self) -> float | None:
        """The fixed target pH, or None (drawn)."""
        return self.goal.target_ph if self.fixed_target else None

    def to_dict(self) -> dict[str, Any]:
        """The run's configuration as ``labconsole evolve --json`` reports it (no LLM key)."""
        return {"task": self.task, "trials": self.trials, "first_trial": self.first_trial, "seed": self.seed, "method": self.method,
                "policy": self.policy, "lab": self.lab, "lab_id": self.lab_id, "profile_seed": self.profile_seed, "memory": self.memory,
                "new_bottle_every": self.new_bottle_every, "target": self.target, "targets": list(self.targets), "tolerance": self.goal.ph_tolerance,
                "target_ec": self.goal.target_ec_us_cm, "vary_sample": self.vary_sample, "max_steps": self.max_steps, "forgetting": self.forgetting,
                "max_records": self.max_records, "record": self.record, "strategist": self.strategist, "stream": self.stream,
                "variants": list(self.variants), "variant_turns": ["+".join(t) for t in self.variant_turns], "turn_offset": self.turn_offset,
                "assistant": self.assistant}


@dataclass
class TrialRow:
    """One point of the learning curve."""

    trial: int
    trial_id: str
    seed: int
    target_ph: float | None
    initial_ph: float | None
    success: bool
    additions: int
    pours: int
    gate_intercepts: int
    lab_time_s: float
    wall_time_s: float
    first_dose_error_ph: float | None
    final_ph: float | None
    retrieved: int
    used: int
    extracted: int
    memory_changes: int
    memory_size: int
    stale_noted: bool
    drift: list[str] = field(default_factory=list)
    #: The lab conditions the trial met (``sim.variants``), its help asked for and ways round blocks.
    variant: str = ""
    assistance_requests: int = 0
    recoveries: list[str] = field(default_factory=list)

    @classmethod
    def of(cls, n: int, result: TrialResult, drift: list[str], memory_size: int, variant: str = "") -> "TrialRow":
        """Trial ``n``'s point, from its own result (``experiments.rows.trial_row``)."""
        row = trial_row(result)
        return cls(trial=n, trial_id=result.trial_id, seed=result.seed, target_ph=row["goal"].get("target_ph"), initial_ph=row["initial_ph"],
                   success=result.success, additions=result.additions, pours=row["pours"], gate_intercepts=result.gate_intercepts,
                   lab_time_s=result.lab_time_s, wall_time_s=result.wall_time_s, first_dose_error_ph=row["first_dose_error_ph"],
                   final_ph=result.final.get("ph"), retrieved=row["retrieved"], used=row["used"], extracted=row["extracted"],
                   memory_changes=result.memory_changes, memory_size=memory_size, stale_noted=row["stale_noted"], drift=drift, variant=variant,
                   assistance_requests=result.assistance_requests, recoveries=row["recoveries"])

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class EvolutionRun:
    config: EvolveConfig
    lab_name: str
    rows: list[TrialRow]
    wall_s: float

    def summary(self, window: int = 20) -> dict[str, Any]:
        """Means over the first and the last ``window`` trials (the paper's last-20 figures)."""
        w = max(1, min(window, len(self.rows)))
        return {"window": w, "first": window_means(self.rows[:w]), "last": window_means(self.rows[-w:]),
                "all": window_means(self.rows), "memory_size": self.rows[-1].memory_size if self.rows else 0,
                "extracted_total": sum(r.extracted for r in self.rows),
                "wall_s_per_trial": round(self.wall_s / max(len(self.rows), 1), 3)}

    def to_dict(self, window: int = 20) -> dict[str, Any]:
        return {"lab": self.lab_name, "config": self.config.to_dict(), "summary": self.summary(window),
                "curve": [r.to_dict() for r in self.rows], "wall_s": round(self.wall_s, 2)}


def window_means(rows: list[TrialRow]) -> dict[str, Any]:
    if not rows:
        return {}
    mean = lambda xs: round(statistics.fmean(xs), 3)  # noqa: E731
    errs = [abs(r.first_dose_error_ph) for r in rows if r.first_dose_error_ph is not None]
    return {"trials": len(rows), "success_rate": mean([float(r.success) for r in rows]), "additions": mean([r.additions for r in rows]), "pours": mean([r.pours for r in rows]),
            "gate_intercepts": mean([r.gate_intercepts for r in rows]), "lab_time_s": mean([r.lab_time_s for r in rows]),
            "first_dose_abs_error_ph": mean(errs) if errs else None, "memory_size": rows[-1].memory_size}


# --------------------------------------------------------------------------- the trial plan


def trial_goal(cfg: EvolveConfig, n: int) -> Goal:
    """The goal of trial ``n`` (1-based): the same for every method given the run seed."""
    rng = np.random.default_rng([cfg.seed, n, 1])
    if cfg.task not in ("ph", "phec"):
        raise ValueError(f"evolve runs the ph and phec tasks (its trial plan draws pH goals), not {cfg.task!r}")
    target = cfg.goal.target_ph if cfg.fixed_target else float(rng.choice(cfg.targets))
    return replace(cfg.goal, target_ph=target)


def trial_spec(cfg: EvolveConfig, n: int) -> RunSpec:
    """What trial ``n`` runs: the run's trial spec with the trial's goal and seed (no camera frames)."""
    return RunSpec.of(cfg, goal=trial_goal(cfg, n), seed=trial_seed(cfg, n), camera_events=False)


def trial_sample(cfg: EvolveConfig, base: Any, n: int) -> Any:
    """The sample the lab hands out in trial ``n``: the lab's buffer at a drawn HPO4-- share."""
    if not cfg.vary_sample:
        return base
    rng = np.random.default_rng([cfg.seed, n, 2])
    total = base.kh2po4_mm + base.na2hpo4_mm
    basic = float(rng.uniform(*BASIC_FRACTION_RANGE))
    return replace(base, kh2po4_mm=round(total * (1 - basic), 4), na2hpo4_mm=round(total * basic, 4))


def trial_seed(cfg: EvolveConfig, n: int) -> int:
    return cfg.seed * 100_000 + n


# --------------------------------------------------------------------------- running


def open_lab(cfg: EvolveConfig) -> tuple[Bench, str]:
    """The lab of the run and its name for reports."""
    if cfg.lab == "chemistry":
        from sim.benches.chemistry import NAME, ChemistryBench

        if cfg.variants:
            raise ValueError(f"the chemistry bench has no lab variants ({', '.join(cfg.variants)}): run them on the MuJoCo lab (--lab mujoco)")
        return ChemistryBench(lab_id=cfg.lab_id, profile_seed=cfg.profile_seed), NAME
    if cfg.lab == "mujoco":
        return session_lab(cfg.lab_id, cfg.profile_seed, variants=cfg.variants), "mujoco (sim.Lab)"
    raise ValueError(f"unknown lab {cfg.lab!r}; use one of {', '.join(LABS)}")


def open_bank(cfg: EvolveConfig) -> ExperienceBank:
    """The run's bank (``:memory:`` when no file is given), with its forgetting switch and bound."""
    return session_bank(cfg.memory or ":memory:", max_records=cfg.max_records, forgetting=cfg.forgetting)


def make_strategist(cfg: EvolveConfig, cassette: Track | None = None) -> Strategist:
    """The run's Strategist (``llm``: texts by the ``cfg.llm`` endpoint, its request recorded
    into or replayed from ``cassette``)."""
    if cfg.strategist == "llm":
        return LLMStrategist(**{k: v for k, v in cfg.llm.items() if k in ("base_url", "model", "api_key", "timeout_s")}, cassette=cassette)
    if cfg.strategist != "deterministic":
        raise ValueError(f"unknown strategist {cfg.strategist!r}; use deterministic or llm")
    return Strategist()


def _advance_profile(lab: Bench, n: int) -> list[str]:
    """Apply the hidden profile's drift events up to trial ``n`` (before its reset)."""
    changes = lab.start_trial(n) if hasattr(lab, "start_trial") else lab.profile.on_trial(n)
    return [f"{c.field}: {c.old:g} -> {c.new:g} ({c.reason})" for c in changes]


def iter_evolution(cfg: EvolveConfig, *, lab: Bench | None = None, bank: ExperienceBank | None = None, cassette: Track | None = None,
                   resumed: bool = False) -> Iterator[TrialRow]:
    """Run the trials one by one, yielding each row as it finishes; every model request of the
    stream (Operator and Strategist) goes into, or comes from, the ``cassette`` track.

    ``resumed``: the trials before ``cfg.first_trial`` ran in an earlier run of this plan (into
    this bank): the lab is advanced through their drift first, so each row names only its own
    trial's drift, as in an uninterrupted run (labconsole/experiments/resume.py).
    """
    own_lab = lab is None
    if lab is None:
        lab, _ = open_lab(cfg)
    own_bank = bank is None
    if bank is None:
        bank = open_bank(cfg)
    lab.profile.new_bottle_every = cfg.new_bottle_every
    if resumed and cfg.new_bottle_every and cfg.first_trial > 1:
        _advance_profile(lab, cfg.first_trial - 1)
    base_sample = lab.profile.sample
    session = Session(lab, bank, cassette)
    strategist = make_strategist(cfg, cassette)
    # Never through a link nor into a special file (docs/security.md).
    stream = open_append(cfg.stream, inputs=[cfg.memory]) if cfg.stream else None
    try:
        for n in range(cfg.first_trial, cfg.first_trial + cfg.trials):
            if cfg.variant_turns:
                # This trial's lab conditions: the same lab (its hidden profile) set up anew.
                session.lab = _turn_lab(cfg, n, session.lab, own_lab)
                own_lab = True
            drift = _advance_profile(session.lab, n) if cfg.new_bottle_every else []
            session.lab.profile.sample = trial_sample(cfg, base_sample, n)
            result = run_trial(session, RunSpec.of(trial_spec(cfg, n), variants=cfg.turn(n)), strategist=strategist)
            row = TrialRow.of(n, result, drift, _bank_size(bank), "+".join(cfg.turn(n)))
            if stream is not None:
                assert result.trajectory is not None
                stream.write(json.dumps({"trial": n, "trial_id": result.trial_id, "success": result.success, "used": result.trajectory.used_experience(),
                                         "new": [e.to_dict() for e in result.learned.experience], "row": row.to_dict()}, default=str) + "\n")
                stream.flush()
            yield row
    finally:
        session.lab.profile.sample = base_sample
        if stream is not None:
            stream.close()
        if own_bank:
            bank.close()
        if own_lab:
            session.lab.close()


def _turn_lab(cfg: EvolveConfig, n: int, lab: Bench, owned: bool) -> Bench:
    """The lab of trial ``n`` of a run whose trials meet lab conditions in turn: the run's lab
    with this trial's conditions (its hidden profile, advanced to the trial, the same)."""
    if cfg.lab != "mujoco":
        raise ValueError(f"the {cfg.lab} bench has no lab variants: run them on the MuJoCo lab (--lab mujoco)")
    trial = lab.profile.trial
    if owned:
        lab.close()
    new = session_lab(cfg.lab_id, cfg.profile_seed, variants=cfg.turn(n))
    new.profile.new_bottle_every = cfg.new_bottle_every
    if trial:
        new.profile.on_trial(trial)
    return new


def run_evolution(cfg: EvolveConfig, *, on_trial: Callable[[TrialRow], None] | None = None, lab: Bench | None = None,
                  bank: ExperienceBank | None = None, cassette: Track | None = None, resumed: bool = False) -> EvolutionRun:
    t0 = time.perf_counter()
    lab_name = "given lab"
    if lab is None:
        lab, lab_name = open_lab(cfg)
        owned = True
    else:
        owned = False
    rows = []
    try:
        for row in iter_evolution(cfg, lab=lab, bank=bank, cassette=cassette, resumed=resumed):
            rows.append(row)
            if on_trial is not None:
                on_trial(row)
    finally:
        if owned:
            lab.close()
    return EvolutionRun(cfg, lab_name, rows, time.perf_counter() - t0)


def _bank_size(bank: ExperienceBank | None) -> int:
    return int(bank.sql("SELECT count(*) FROM experiences")[1][0][0]) if bank is not None else 0
