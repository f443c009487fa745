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
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from agents.evolution.llm_strategist import LLMStrategist
from agents.evolution.strategist import Strategist
from agents.loop.trajectory import Trajectory
from agents.goals import Goal
from labconsole.session import RunSpec, Session, goal_for, run_trial

LABS = ("mujoco", "chemistry")
#: Targets a pH trial draws from (acid for the first three, base for the last).
DEFAULT_TARGETS = (4.5, 5.0, 5.5, 8.5)
#: The sample's share of phosphate as HPO4-- is drawn in this range each trial (initial pH
#: ~6.3 to ~7.9 for a 1 mM phosphate sample); its total phosphate stays the lab's.
BASIC_FRACTION_RANGE = (0.1, 0.85)


#: Flat names a caller may give for parts of ``EvolveConfig.spec`` (and ``dataclasses.replace``
#: may pass): each sets the one value of the spec it names, there is no second copy.
RUN_PARTS = ("seed", "method", "policy", "lab_id", "profile_seed", "memory", "record", "llm", "max_steps")
GOAL_PARTS = ("task", "target", "tolerance", "target_ec")


@dataclass(init=False)
class EvolveConfig:
    """One continual run (what ``labconsole evolve`` parses its flags into).

    ``spec`` is what every trial runs: method, policy, lab id and hidden profile, bank file,
    recording, LLM endpoint, max steps, and the goal template (task, tolerances, EC target).
    ``spec.seed`` is the run seed: each trial's own seed and goal target follow from it and the
    trial number (:func:`trial_spec`). The other fields are the plan of the run.

    The spec's parts may also be given by their flat names (``seed=``, ``method=``, ``task=``,
    ``target=`` ...: :data:`RUN_PARTS`, :data:`GOAL_PARTS`); they set the spec, and read back as
    properties. ``target=`` fixes the target pH of every trial (None: drawn from ``targets``).
    """

    spec: RunSpec
    trials: int = 20
    #: Number of the first trial: a method without memory run on trials 81..100 sees exactly
    #: what a full run's last 20 trials see (with no drift); a method with memory does not.
    first_trial: int = 1
    lab: str = "mujoco"
    #: A new bottle every K trials (0: never); which bottle is the hidden profile's choice.
    new_bottle_every: int = 0
    #: Target pH values a trial draws from.
    targets: tuple[float, ...] = DEFAULT_TARGETS
    #: Every trial at the spec's goal target pH (``--target``) instead of one drawn from ``targets``.
    fixed_target: bool = False
    #: Draw the sample's buffer ratio per trial (varying starting pH); off: the lab's own sample.
    vary_sample: bool = True
    forgetting: bool = True
    max_records: int | None = 5000
    strategist: str = "deterministic"
    #: Where to write the extracted-experience stream (JSON lines) for replays.
    stream: str | None = None

    def __init__(self, *, spec: RunSpec | None = None, trials: int = 20, first_trial: int = 1, lab: str = "mujoco", new_bottle_every: int = 0,
                 targets: tuple[float, ...] = DEFAULT_TARGETS, fixed_target: bool = False, vary_sample: bool = True, forgetting: bool = True,
                 max_records: int | None = 5000, strategist: str = "deterministic", stream: str | None = None, **parts: Any) -> None:
        unknown = set(parts) - set(RUN_PARTS) - set(GOAL_PARTS)
        if unknown:
            raise TypeError(f"EvolveConfig has no {', '.join(sorted(unknown))}; its parts are {', '.join(f.name for f in fields(self))}, {', '.join(RUN_PARTS + GOAL_PARTS)}")
        spec = spec if spec is not None else RunSpec(goal=goal_for("ph"), camera_events=False)
        goal_parts = {k: parts[k] for k in GOAL_PARTS if k in parts}
        if goal_parts:
            spec = replace(spec, goal=_goal_with(spec.goal, goal_parts))
            if "target" in goal_parts:
                fixed_target = goal_parts["target"] is not None
        run_parts = {k: parts[k] for k in RUN_PARTS if k in parts}
        self.spec = replace(spec, **run_parts) if run_parts else spec
        self.trials, self.first_trial, self.lab, self.new_bottle_every = trials, first_trial, lab, new_bottle_every
        self.targets, self.fixed_target, self.vary_sample = tuple(targets), fixed_target, vary_sample
        self.forgetting, self.max_records, self.strategist, self.stream = forgetting, max_records, strategist, stream

    # The spec's parts, read where the plan or a report needs them.
    task = property(lambda self: self.spec.goal.task)
    seed = property(lambda self: self.spec.seed, doc="The run seed.")
    method = property(lambda self: self.spec.method)
    policy = property(lambda self: self.spec.policy)
    lab_id = property(lambda self: self.spec.lab_id)
    profile_seed = property(lambda self: self.spec.profile_seed)
    memory = property(lambda self: self.spec.memory)
    record = property(lambda self: self.spec.record)
    llm = property(lambda self: self.spec.llm)
    max_steps = property(lambda self: self.spec.max_steps)
    tolerance = property(lambda self: self.spec.goal.ph_tolerance)
    target_ec = property(lambda self: self.spec.goal.target_ec_us_cm)
    target = property(lambda self: self.spec.goal.target_ph if self.fixed_target else None, doc="The fixed target pH, or None (drawn).")

    def to_dict(self) -> dict[str, Any]:
        """The run's configuration as ``labconsole evolve --json`` reports it (no LLM key)."""
        return {"task": self.task, "trials": self.trials, "first_trial": self.first_trial, "seed": self.seed, "method": self.method,
                "policy": self.policy, "lab": self.lab, "lab_id": self.lab_id, "profile_seed": self.profile_seed, "memory": self.memory,
                "new_bottle_every": self.new_bottle_every, "target": self.target, "targets": list(self.targets), "tolerance": self.tolerance,
                "target_ec": self.target_ec, "vary_sample": self.vary_sample, "max_steps": self.max_steps, "forgetting": self.forgetting,
                "max_records": self.max_records, "record": self.record, "strategist": self.strategist, "stream": self.stream}


def _goal_with(goal: Goal, parts: dict[str, Any]) -> Goal:
    """``goal`` with the flat goal parts given (a new task starts from that task's defaults)."""
    task = parts.get("task", goal.task)
    same = task == goal.task
    return goal_for(task, target=parts["target"] if "target" in parts else (goal.target_ph if same else None),
                    tolerance=parts.get("tolerance", goal.ph_tolerance),
                    target_ec=parts["target_ec"] if "target_ec" in parts else (goal.target_ec_us_cm if same else None),
                    ec_tolerance=goal.ec_tolerance_us_cm, liquid=goal.liquid, mass=goal.target_mass_g if same else None)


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
    target = cfg.spec.goal.target_ph if cfg.fixed_target else float(rng.choice(cfg.targets))
    return replace(cfg.spec.goal, target_ph=target)


def trial_spec(cfg: EvolveConfig, n: int) -> RunSpec:
    """What trial ``n`` runs: the run's spec with the trial's goal and seed (no camera frames)."""
    return replace(cfg.spec, goal=trial_goal(cfg, n), seed=trial_seed(cfg, n), camera_events=False)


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


class _GivenSession(Session):
    """A Session over a lab and a bank built here (so the chemistry bench, the bank's forgetting
    switch and its bound can be chosen); everything else is ``session.Session``."""

    def __init__(self, lab: Any, bank: Any):  # noqa: D107 - no super().__init__: both are given
        self.lab, self.bank = lab, bank


def open_lab(cfg: EvolveConfig) -> tuple[Any, str]:
    """The lab of the run and its name for reports."""
    if cfg.lab == "chemistry":
        from sim.benches.chemistry import NAME, ChemistryBench

        return ChemistryBench(lab_id=cfg.lab_id, profile_seed=cfg.profile_seed), NAME
    if cfg.lab == "mujoco":
        from sim import Lab, LabCfg

        return Lab(LabCfg(lab_id=cfg.lab_id, profile_seed=cfg.profile_seed, camera=True)), "mujoco (sim.Lab)"
    raise ValueError(f"unknown lab {cfg.lab!r}; use one of {', '.join(LABS)}")


def open_bank(cfg: EvolveConfig) -> Any:
    from memory import ExperienceBank

    path = cfg.memory or ":memory:"
    if path != ":memory:":
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    return ExperienceBank(path, max_records=cfg.max_records, forgetting=cfg.forgetting)


def make_strategist(cfg: EvolveConfig) -> Strategist:
    if cfg.strategist == "llm":
        return LLMStrategist(**{k: v for k, v in cfg.llm.items() if k in ("base_url", "model", "api_key", "timeout_s")})
    if cfg.strategist != "deterministic":
        raise ValueError(f"unknown strategist {cfg.strategist!r}; use deterministic or llm")
    return Strategist()


class _Capture(Strategist):
    """Wraps the strategist in use and keeps what it extracted from the last trial."""

    def __init__(self, inner: Strategist):
        self.inner, self.last = inner, []
        self.name = inner.name

    def extract(self, trajectory: Trajectory, goal: Goal, lab_id: str) -> list[Any]:
        self.last = self.inner.extract(trajectory, goal, lab_id)
        return self.last


def _advance_profile(lab: Any, n: int) -> list[str]:
    """Apply the hidden profile's drift events up to trial ``n`` (before its reset)."""
    changes = lab.start_trial(n) if hasattr(lab, "start_trial") else lab.profile.on_trial(n)
    return [f"{c.field}: {c.old:g} -> {c.new:g} ({c.reason})" for c in changes]


def iter_evolution(cfg: EvolveConfig, *, lab: Any = None, bank: Any = None) -> Iterator[TrialRow]:
    """Run the trials one by one, yielding each row as it finishes."""
    own_lab = lab is None
    if lab is None:
        lab, _ = open_lab(cfg)
    own_bank = bank is None
    if bank is None:
        bank = open_bank(cfg)
    lab.profile.new_bottle_every = cfg.new_bottle_every
    base_sample = lab.profile.sample
    session = _GivenSession(lab, bank)
    capture = _Capture(make_strategist(cfg))
    stream = open(cfg.stream, "a") if cfg.stream else None
    try:
        for n in range(cfg.first_trial, cfg.first_trial + cfg.trials):
            drift = _advance_profile(lab, n) if cfg.new_bottle_every else []
            lab.profile.sample = trial_sample(cfg, base_sample, n)
            spec = trial_spec(cfg, n)
            goal = spec.goal
            capture.last = []
            events = _TrialEvents()
            result = run_trial(session, spec, subscribers=[events], strategist=capture)
            row = events.row(n, result, goal, capture.last if result.method == "labevolver" else [], drift, _bank_size(bank))
            if stream is not None:
                stream.write(json.dumps({"trial": n, "trial_id": result.trial_id, "success": result.success, "used": events.used,
                                         "new": [e.to_dict() for e in capture.last] if result.method == "labevolver" else [],
                                         "row": row.to_dict()}, default=str) + "\n")
                stream.flush()
            yield row
    finally:
        lab.profile.sample = base_sample
        if stream is not None:
            stream.close()
        if own_bank:
            bank.close()
        if own_lab:
            lab.close()


def run_evolution(cfg: EvolveConfig, *, on_trial: Callable[[TrialRow], None] | None = None, lab: Any = None, bank: Any = None) -> EvolutionRun:
    t0 = time.perf_counter()
    lab_name = "given lab"
    if lab is None:
        lab, lab_name = open_lab(cfg)
        owned = True
    else:
        owned = False
    rows = []
    try:
        for row in iter_evolution(cfg, lab=lab, bank=bank):
            rows.append(row)
            if on_trial is not None:
                on_trial(row)
    finally:
        if owned:
            lab.close()
    return EvolutionRun(cfg, lab_name, rows, time.perf_counter() - t0)


def _bank_size(bank: Any) -> int:
    return int(bank.sql("SELECT count(*) FROM experiences")[1][0][0]) if bank is not None else 0


class _TrialEvents:
    """What the event stream says about one trial, for its row of the curve."""

    def __init__(self) -> None:
        self.retrieved: set[str] = set()
        self.used: list[str] = []
        self.stale = False
        self.initial_ph: float | None = None
        self.pours: int | None = None
        self._first_after: float | None = None

    def __call__(self, event: dict[str, Any]) -> None:
        t, data = event["type"], event["data"]
        if t == "state":
            self.state(data)
        elif t == "retrieval":
            self.retrieved.update(data.get("ids", []))
        elif t == "proposal":
            for i in data.get("used_experience", []):
                if i not in self.used:
                    self.used.append(i)
            if data.get("action", {}).get("action") == "note" and "stale" in data.get("intent", ""):
                self.stale = True

    def row(self, n: int, result: Any, goal: Goal, extracted: list[Any], drift: list[str], size: int) -> TrialRow:
        return TrialRow(trial=n, trial_id=result.trial_id, seed=result.seed, target_ph=goal.target_ph,
                        initial_ph=self.initial_ph, success=result.success, additions=result.additions, pours=self.pours if self.pours is not None else result.additions,
                        gate_intercepts=result.gate_intercepts, lab_time_s=result.lab_time_s, wall_time_s=result.wall_time_s,
                        first_dose_error_ph=self.first_error(goal), final_ph=result.final.get("ph"), retrieved=len(self.retrieved),
                        used=len(self.used), extracted=len(extracted), memory_changes=result.memory_changes, memory_size=size,
                        stale_noted=self.stale, drift=drift)

    def first_error(self, goal: Goal) -> float | None:
        if self._first_after is None or goal.target_ph is None:
            return None
        return round(self._first_after - goal.target_ph, 3)

    def state(self, data: dict[str, Any]) -> None:
        if "pours" in data:  # every pour tried, also those the balance saw deliver nothing
            self.pours = len(data["pours"])
        readings = data.get("readings", [])
        if readings and readings[0].get("ph") is not None:
            self.initial_ph = float(readings[0]["ph"])
        # The first acid or base dose (a pH+EC trial may add salt first, which moves no pH).
        adds = data.get("additions", [])
        i = next((n for n, a in enumerate(adds) if a.get("reagent") in ("HCl", "NaOH")), None)
        if i is None:
            return
        after = next((r for r in readings if r.get("after_additions") == i + 1 and r.get("ph") is not None), None)
        if after is not None:
            self._first_after = float(after["ph"])
