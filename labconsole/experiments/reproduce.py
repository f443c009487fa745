"""``labconsole reproduce``: the paper's experiments, run on the MuJoCo lab, one command.

Each experiment is a stream of trials (a unit of ``labconsole.cluster``: in this process one
after another by default, on Ray with ``--cluster``); every trial leaves one JSON row. The rows
are summarised beside the paper's figures in ``report.md`` (``labconsole.experiments.report``).

Experiments (the issue's table) and how each is posed here:

* ``pour``: pour 20 g of water, per method: fixed-gain PD (Inner-only: the planner's one gain
  set for every liquid), adaptive PD (``adaptive_pd``: gains adapted from the flow measured in
  the trial, no memory), LabEvolver (from remembered pours); MAE (from the beaker's true mass)
  and pour time (the pour skill's own time summed over the trial's pours, s of lab time).
* ``transfer``: LabEvolver pours water, sucrose 50 % and olive oil x 10/20/30/40 g, its bank
  carried over; share within +-0.2 g and MAE.
* ``ph``: pH 5, Act / ReAct / Inner-only / LabEvolver over seeds: additions, lab time, gate
  intercepts.
* ``ph_transfer``: targets 3 to 10.5 from a bank of pH-5 experience (LabEvolver) against
  Inner-only.
* ``phec``: the four paper targets under none (empty bank) / partial (pH experience only) /
  full (pH-EC experience from one warm-up pass over the targets).
* ``memory``: a mixed stream (pour, pH, pH-EC) with forgetting, without forgetting, and
  store-all (no forgetting, no bound): bank size at the end and success.

Only this module (``labconsole``) reads the simulator's ground truth, for the figures.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

from agents.goals import DEFAULT_LIQUID, POUR_LIQUIDS, Goal
from labconsole.experiments.backbones import PLANNER, Backbone, merge_cassettes, unit_backbone

if TYPE_CHECKING:
    from labconsole.session import Session

#: Sizes of each experiment: (quick, full).
SIZES: dict[str, tuple[int, int]] = {
    # Pours are cheap (~2 s of CPU): the quick run keeps the paper's sizes for them.
    "pour_trials": (8, 10),  # 20 g water trials per method
    "transfer_rounds": (4, 4),  # passes over 3 liquids x 4 masses (4 passes: 48 pours)
    "ph_seeds": (2, 5),
    "memory_trials": (12, 500),  # per bank variant (the paper's 500-trial stream in the full run)
}
PH_TRANSFER_TARGETS = {True: (3.0, 7.0, 10.5), False: (3.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.5)}
PHEC_TARGETS = ((6.0, 200.0), (6.0, 300.0), (9.0, 200.0), (9.0, 300.0))
POUR_MASSES = (10.0, 20.0, 30.0, 40.0)
LIQUIDS = POUR_LIQUIDS
PH_METHODS = ("act", "react", "inner", "labevolver")


@dataclass(kw_only=True)
class ReproduceConfig:
    """One reproduction run (what ``labconsole reproduce`` parses its flags into)."""

    out: str
    quick: bool = False
    lab_id: str = "lab-1"
    profile_seed: int = 0
    #: Scale every size down to this many trials at most (a test of the command); None: no cap.
    max_trials: int | None = None
    #: Only these experiments (None: all).
    only: tuple[str, ...] | None = None
    #: The Operator of every trial: ``planner``, or ``llm`` (the ``llm`` endpoint, as ``run --policy llm``).
    policy: str = "planner"
    #: The LLM policy's settings (``RunSpec.llm``) for ``policy="llm"`` and the LLM Strategist.
    llm: dict[str, Any] = field(default_factory=dict)
    #: The LabEvolver streams' experience extractor: ``deterministic`` or ``llm`` (the stream's model).
    strategist: str = "deterministic"
    #: ``--models``: name -> the LLM policy's settings; the pH experiment runs once more per model
    #: (rows of experiment ``ph_backbone``), beside the planner's.
    models: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: The models' endpoint configs for the report (``labconsole.llm_endpoints.Endpoint``, no key).
    endpoints: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: Operator steps a model's trial may take (the planner's trials may take 120).
    llm_max_steps: int = 120
    #: A cassette file to record every model request into (each unit's track merged into it), or
    #: to replay the run from (no endpoint; a request that differs stops the unit).
    llm_record: str | None = None
    llm_replay: str | None = None
    #: The lab conditions the variants experiment meets, each a composition (empty: every
    #: variant alone).
    variants: tuple[tuple[str, ...], ...] = ()
    #: Who answers the agent's requests for help (``auto`` or ``never``).
    assistant: str = "auto"

    def size(self, name: str) -> int:
        n = SIZES[name][0 if self.quick else 1]
        return n if self.max_trials is None else max(1, min(n, self.max_trials))

    def wants(self, name: str) -> bool:
        return self.only is None or name in self.only

    def to_dict(self) -> dict[str, Any]:
        """Everything, keys included: what the units get (``public_dict`` is what is written down)."""
        return asdict(self)

    def public_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` for results.json and the report: no API key."""
        d = self.to_dict()
        d["llm"] = {k: v for k, v in d["llm"].items() if k != "api_key"}
        d["models"] = {n: {k: v for k, v in o.items() if k != "api_key"} for n, o in d["models"].items()}
        return d


# --------------------------------------------------------------------------- one trial


@contextmanager
def pour_tap(traces: list[list[tuple[float, float, float]]]) -> Iterator[None]:
    """Record each pour's trace (lab time since its start s, mass in the target g, tilt rad) from
    the simulator's pour model, for the pour-trace plots (the benchmark's view, not the agent's)."""
    from sim import pouring

    original = pouring.PourModel.step

    def step(self: Any, dt_s: float, tilt_rad: float, fall_m: float, into_target: bool, substeps: int = 4) -> float:
        landed = original(self, dt_s, tilt_rad, fall_m, into_target, substeps)
        trace = self.__dict__.setdefault("_trace", None)
        if trace is None:
            trace = self.__dict__["_trace"] = []
            traces.append(trace)
        t = trace[-1][0] + dt_s if trace else dt_s
        trace.append((round(t, 3), round(self.ledger.poured_g, 3), round(tilt_rad, 3)))
        return landed

    pouring.PourModel.step = step  # type: ignore[method-assign]
    try:
        yield
    finally:
        pouring.PourModel.step = original  # type: ignore[method-assign]


def run_one(session: Session, goal: Goal, method: str, seed: int, *, traces: bool = False, by: Backbone = PLANNER, assistant: str = "auto") -> dict[str, Any]:
    """One trial on ``session`` operated ``by`` the planner or a model; its row
    (``experiments.rows.trial_row``, with the backbone's name) and the simulator's truth the
    report needs (the beaker's liquid; for a pour, the error and the pour trace)."""
    from labconsole.experiments.rows import trial_row
    from labconsole.session import RunSpec, run_trial

    caught: list[list[tuple[float, float, float]]] = []
    spec = RunSpec(goal=goal, method=method, seed=seed, lab_id=session.lab.profile.lab_id, camera_events=False, max_steps=by.max_steps,
                   policy=by.policy, llm=by.llm, assistant=assistant)
    if traces:
        with pour_tap(caught):
            r = run_trial(session, spec, strategist=by.strategist)
    else:
        r = run_trial(session, spec, strategist=by.strategist)
    truth = session.lab.truth()["vessels"].get("beaker", {})
    row: dict[str, Any] = {**trial_row(r), "backbone": by.name, "truth_liquid_g": round(float(truth.get("liquid_g", 0.0)), 3)}
    if goal.task == "pour":
        row["error_g"] = round(row["truth_liquid_g"] - float(goal.target_mass_g or 0.0), 3)
        if traces and caught:
            row["trace"] = joined_trace(caught)
    return row


def joined_trace(caught: list[list[tuple[float, float, float]]]) -> list[tuple[float, float, float]]:
    """The trial's pours one after another (pour time, not the moves between them), ~300 points."""
    joined: list[tuple[float, float, float]] = []
    t0 = m0 = 0.0
    for trace in caught:
        joined += [(round(t + t0, 3), round(m + m0, 3), tilt) for t, m, tilt in trace]
        t0, m0 = joined[-1][0], joined[-1][1]
    return joined[:: max(1, len(joined) // 300)]


def _session(cfg: ReproduceConfig, memory: str | None, *, variants: tuple[str, ...] = (), by: Backbone = PLANNER, **bank_options: Any) -> Session:
    """The reproduction's lab (``variants`` applied), a bank at ``memory`` (none when None), and
    the backbone's cassette track for the model's requests."""
    from labconsole.session import Session, open_bank, open_lab

    return Session(open_lab(cfg.lab_id, cfg.profile_seed, variants=variants), open_bank(memory, **bank_options) if memory is not None else None, by.track)


def _bank_size(session: Session) -> int:
    if session.bank is None:
        return 0
    return int(session.bank.sql("SELECT count(*) FROM experiences")[1][0][0])


# --------------------------------------------------------------------------- the streams


def stream_pour(workdir: Path, cfg_d: dict[str, Any], method: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """20 g of water, ``size('pour_trials')`` trials of one method (LabEvolver with its bank)."""
    cfg = ReproduceConfig(**cfg_d)
    memory = str(workdir / "pour.duckdb") if method == "labevolver" else None
    with unit_backbone(cfg, workdir) as by:
        session = _session(cfg, memory, by=by)
        try:
            for i in range(cfg.size("pour_trials")):
                row = run_one(session, Goal(task="pour", liquid=DEFAULT_LIQUID, target_mass_g=20.0), method, 1000 + i, traces=i in (0, cfg.size("pour_trials") - 1), by=by)
                yield i, {**row, "experiment": "pour", "trial": i + 1}
        finally:
            session.close()


def stream_transfer(workdir: Path, cfg_d: dict[str, Any]) -> Iterator[tuple[int, dict[str, Any]]]:
    """LabEvolver over the three liquids x four masses, rounds of all twelve, one bank."""
    cfg = ReproduceConfig(**cfg_d)
    with unit_backbone(cfg, workdir) as by:
        session = _session(cfg, str(workdir / "transfer.duckdb"), by=by)
        try:
            yield from _transfer_rounds(cfg, session, by)
        finally:
            session.close()


def _transfer_rounds(cfg: ReproduceConfig, session: Session, by: Backbone) -> Iterator[tuple[int, dict[str, Any]]]:
    i = 0
    for rnd in range(cfg.size("transfer_rounds")):
        for liquid in LIQUIDS:
            for mass in POUR_MASSES:
                row = run_one(session, Goal(task="pour", liquid=liquid, target_mass_g=mass), "labevolver", 2000 + i, traces=rnd == 0 and mass == 20.0, by=by)
                yield i, {**row, "experiment": "transfer", "round": rnd + 1}
                i += 1
                if cfg.max_trials is not None and i >= cfg.max_trials:
                    return


def stream_ph(workdir: Path, cfg_d: dict[str, Any], method: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """pH 5 over seeds for one method. LabEvolver then keeps going: transfer targets from its
    pH-5 bank, and the pH-EC conditions partial (that bank) and full (after a pH-EC warm-up)."""
    cfg = ReproduceConfig(**cfg_d)
    with unit_backbone(cfg, workdir) as by:
        yield from _ph_stream(cfg, workdir, method, by)


def stream_ph_backbone(workdir: Path, cfg_d: dict[str, Any], method: str, model: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """pH 5 over seeds for one method, operated by ``model`` (one of ``--models``): the
    backbone table's rows (experiment ``ph_backbone``), on the same seeds as the planner's."""
    cfg = ReproduceConfig(**cfg_d)
    with unit_backbone(cfg, workdir, model) as by:
        yield from _ph_stream(cfg, workdir, method, by, experiment="ph_backbone")


def _ph_stream(cfg: ReproduceConfig, workdir: Path, method: str, by: Backbone, experiment: str = "ph") -> Iterator[tuple[int, dict[str, Any]]]:
    memory = str(workdir / "ph.duckdb") if method == "labevolver" else None
    session = _session(cfg, memory, by=by)
    i = 0
    try:
        for s in range(cfg.size("ph_seeds")):
            row = run_one(session, Goal(task="ph", target_ph=5.0), method, 1 + s, by=by)
            yield i, {**row, "experiment": experiment, "trial": s + 1, "memory_size": _bank_size(session)}
            i += 1
        if experiment == "ph" and method in ("inner", "labevolver") and (cfg.wants("ph_transfer") or cfg.wants("phec")):
            ph_bank = _snapshot(session, workdir, "ph-experience")
            for target in PH_TRANSFER_TARGETS[cfg.quick] if cfg.wants("ph_transfer") else ():
                row = run_one(session, Goal(task="ph", target_ph=target), method, 3000 + int(target * 10), by=by)
                yield i, {**row, "experiment": "ph_transfer"}
                i += 1
            if method == "labevolver" and ph_bank is not None and cfg.wants("phec"):
                yield from _phec_conditions(cfg, workdir, ph_bank, start=i, by=by)
    finally:
        session.close()


def _snapshot(session: Session, workdir: Path, name: str) -> Path | None:
    """Copy the session's bank (idle between trials) to ``workdir/NAME.duckdb``."""
    if session.bank is None:
        return None
    from labconsole.session import copy_bank

    dst = workdir / f"{name}.duckdb"
    copy_bank(session.bank.path, dst)
    return dst


def _phec_conditions(cfg: ReproduceConfig, workdir: Path, ph_bank: Path, start: int, by: Backbone = PLANNER) -> Iterator[tuple[int, dict[str, Any]]]:
    from labconsole.session import copy_bank

    i = start
    targets = PHEC_TARGETS if cfg.max_trials is None else PHEC_TARGETS[: max(1, min(4, cfg.max_trials))]
    for condition in ("none", "partial", "full"):
        path = workdir / f"phec-{condition}.duckdb"
        if condition != "none":
            copy_bank(ph_bank, path)
        session = _session(cfg, str(path), by=by)
        try:
            if condition == "full":
                for k, (ph, ec) in enumerate(targets):  # the warm-up pass that gathers pH-EC experience
                    row = run_one(session, Goal(task="phec", target_ph=ph, target_ec_us_cm=ec), "labevolver", 4100 + k, by=by)
                    yield i, {**row, "experiment": "phec_warmup", "condition": condition}
                    i += 1
            for k, (ph, ec) in enumerate(targets):
                if condition == "none":  # no experience at all: a fresh bank per target
                    session.close()
                    path.unlink(missing_ok=True)
                    session = _session(cfg, str(path), by=by)
                row = run_one(session, Goal(task="phec", target_ph=ph, target_ec_us_cm=ec), "labevolver", 4000 + k, by=by)
                yield i, {**row, "experiment": "phec", "condition": condition}
                i += 1
        finally:
            session.close()


def memory_goals(n: int, seed: int = 500) -> list[Goal]:
    """The mixed stream's goals: a seeded draw of pours (liquid, 5..45 g), pH targets (3..10.5)
    and the paper's four pH-EC targets, the same sequence for every bank variant. Drawn, not a
    short cycle, so the bank meets new cases along the stream and forgetting has work to do."""
    import random

    rng = random.Random(seed)
    goals: list[Goal] = []
    for _ in range(n):
        kind = rng.choice(("pour", "ph", "phec"))
        if kind == "pour":
            goals.append(Goal(task="pour", liquid=rng.choice(LIQUIDS), target_mass_g=round(rng.uniform(5.0, 45.0) * 2) / 2))
        elif kind == "ph":
            goals.append(Goal(task="ph", target_ph=round(rng.uniform(3.0, 10.5), 1)))
        else:
            ph, ec = rng.choice(PHEC_TARGETS)
            goals.append(Goal(task="phec", target_ph=ph, target_ec_us_cm=ec))
    return goals


def stream_memory(workdir: Path, cfg_d: dict[str, Any], variant: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """A mixed stream (pour, pH, pH-EC) of LabEvolver; bank with forgetting, without, store-all."""
    cfg = ReproduceConfig(**cfg_d)
    workdir.mkdir(parents=True, exist_ok=True)
    kw = {"forgetting": {"forgetting": True}, "no_forgetting": {"forgetting": False}, "store_all": {"forgetting": False, "max_records": None, "merge": False}}[variant]
    goals = memory_goals(cfg.size("memory_trials"))
    with unit_backbone(cfg, workdir) as by:
        session = _session(cfg, str(workdir / f"memory-{variant}.duckdb"), by=by, **kw)
        try:
            for n, goal in enumerate(goals):
                row = run_one(session, goal, "labevolver", 5000 + n, by=by)
                yield n, {**row, "experiment": "memory", "variant": variant, "trial": n + 1, "memory_size": _bank_size(session)}
        finally:
            session.close()


# --------------------------------------------------------------------------- running all


def units(cfg: ReproduceConfig) -> list[Any]:
    """The experiments as executor units."""
    from labconsole.cluster import FnStreamUnit

    d = cfg.to_dict()
    out: list[Any] = []
    if cfg.wants("pour"):
        for m in ("inner", "adaptive_pd", "labevolver"):
            out.append(FnStreamUnit(f"pour-{m}", stream_pour, cfg.size("pour_trials"), (d, m)))
    if cfg.wants("transfer"):
        n = cfg.size("transfer_rounds") * 12 if cfg.max_trials is None else min(cfg.max_trials, 12)
        out.append(FnStreamUnit("transfer", stream_transfer, n, (d,)))
    if cfg.wants("ph") or cfg.wants("ph_transfer") or cfg.wants("phec"):
        for m in PH_METHODS:
            out.append(FnStreamUnit(f"ph-{m}", stream_ph, cfg.size("ph_seeds"), (d, m)))
    if cfg.wants("ph"):
        for model in cfg.models:  # the backbone table: the same pH 5 seeds per model
            for m in PH_METHODS:
                out.append(FnStreamUnit(f"ph-{m}@{model}", stream_ph_backbone, cfg.size("ph_seeds"), (d, m, model)))
    if cfg.wants("variants"):
        n = len(variant_plan(cfg))
        for m in ("inner", "labevolver"):
            out.append(FnStreamUnit(f"variants-{m}", stream_variants, n * (2 if m == "labevolver" else 1), (d, m)))
    if cfg.wants("memory"):
        for v in ("forgetting", "no_forgetting", "store_all"):
            out.append(FnStreamUnit(f"memory-{v}", stream_memory, cfg.size("memory_trials"), (d, v)))
    return out


def commit() -> str:
    """The commit of the code that runs (asked in the package's own folder, so a run started
    anywhere names it), else the installed version."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        from labconsole import __version__

        return f"not a git checkout (labevolver-console {__version__})"


def reproduce(cfg: ReproduceConfig, *, cluster: str = "local", cluster_dir: str | None = None, progress: Any = None, argv: list[str] | None = None,
              force: bool = False) -> dict[str, Any]:
    """Run every experiment and write ``report.md``, the plots and ``results.json`` to ``cfg.out``
    (each file whole, then renamed; existing ones replaced only with ``force``)."""
    from labconsole.cluster import open_executor
    from labconsole.experiments import report
    from labconsole.outputs import check_folder

    out = check_folder(cfg.out)
    at_commit = commit()  # what the run starts from (HEAD may move while it runs)
    t0 = time.perf_counter()
    executor = open_executor(cluster, workdir=cluster_dir or str(out / "work"))
    results = executor.run(units(cfg), on_row=progress)
    rows = [r for u in results for r in u.rows]
    failed = [u.to_dict() for u in results if not u.ok]
    if cfg.llm_record:
        merge_cassettes([Path(u.workdir) for u in results if u.workdir], Path(cfg.llm_record))
    wall = time.perf_counter() - t0
    summary = report.summarise(rows)
    doc = {"config": cfg.public_dict(), "commit": at_commit, "cluster": cluster, "wall_s": round(wall, 1), "failed_units": failed,
           "summary": summary, "rows": rows, "command": "labconsole " + " ".join(argv or [])}
    report.write(out, doc, rows, force=force)
    if cluster_dir is None:
        shutil.rmtree(out / "work", ignore_errors=True)
    return doc


def mean(xs: list[float]) -> float | None:
    xs = [float(x) for x in xs if x is not None]
    return round(statistics.fmean(xs), 3) if xs else None


# --------------------------------------------------------------------------- lab variants


#: The goal each task family meets its variants with: the paper's pH 5, the pour's 20 g of water
#: and the pH-EC target a strong salt would overshoot (pH 6, EC 300 uS/cm).
VARIANT_GOALS = {"ph": Goal(task="ph", target_ph=5.0), "pour": Goal(task="pour", liquid=DEFAULT_LIQUID, target_mass_g=20.0),
                 "phec": Goal(task="phec", target_ph=6.0, target_ec_us_cm=300.0)}


def variant_plan(cfg: ReproduceConfig) -> list[tuple[str, ...]]:
    """The lab conditions the variants experiment meets: the ones asked for (``variants``), else
    every variant of ``sim.variants`` alone."""
    from sim.variants import VARIANTS

    names = [tuple(v) for v in cfg.variants] if cfg.variants else [(v,) for v in VARIANTS]
    return names[: cfg.max_trials] if cfg.max_trials is not None else names


def stream_variants(workdir: Path, cfg_d: dict[str, Any], method: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """Each lab variant on its task family's goal (``VARIANT_GOALS``; a composition on its first
    variant's); LabEvolver meets each variant twice with one bank (its second visit is where a
    safety record can take the way round before the gate would block), Inner-only once."""
    from sim.variants import variant_task

    cfg = ReproduceConfig(**{**cfg_d, "variants": tuple(tuple(v) for v in cfg_d.get("variants") or ())})
    workdir.mkdir(parents=True, exist_ok=True)
    memory = str(workdir / "variants.duckdb") if method == "labevolver" else None
    names = variant_plan(cfg)
    i = 0
    with unit_backbone(cfg, workdir) as by:
        for visit in (1, 2) if method == "labevolver" else (1,):
            for v in names:
                session = _session(cfg, memory, variants=v, by=by)
                try:
                    row = run_one(session, VARIANT_GOALS[variant_task(v)], method, 6000 + i, by=by, assistant=cfg.assistant)
                finally:
                    session.close()
                yield i, {**row, "experiment": "variants", "variant": "+".join(v), "visit": visit}
                i += 1
