"""The one place that wires sim + agents + memory + recordings together for a trial.

:class:`RunSpec` is the one description of a trial run: the ``run`` command, the New-trial
dialog, the lab process and the continual runs (``experiments/continual.py`` holds one) all
build it, and :func:`goal_for` is the one way they turn a task and its values into a goal.
"""

from __future__ import annotations

import json
import os
import platform
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from agents.goals import Goal
from agents.lab_interface import LabInterface
from agents.loop.config import TrialConfig

if TYPE_CHECKING:  # the trial machinery loads with the first Session, not with the spec
    from agents.evolution.outer import Extractor
    from agents.loop.after import AfterTrial
    from agents.loop.assistance import Assistant
    from agents.loop.ports import Subscriber, TrialBank
    from agents.loop.trial import TrialControl, TrialResult, TrialRunner
    from agents.policies.cassette import Track
    from agents.safety.approval import Approver
    from memory import ExperienceBank
    from recordings import RecordingWriter

#: Goal values a person need not give (pH, uS/cm, g).
DEFAULT_TARGET_PH = {"ph": 5.0, "phec": 6.0}
DEFAULT_TARGET_EC = 300.0
DEFAULT_MASS_G = 20.0


def goal_for(task: str, *, target: float | None = None, tolerance: float = 0.2, target_ec: float | None = None,
             ec_tolerance: float = 30.0, liquid: str | None = None, mass: float | None = None) -> Goal:
    """The goal of ``task`` with the values given and the defaults for the rest.

    Args:
        task: ``ph``, ``phec`` or ``pour``.
        target: Target pH (ph: 5.0, phec: 6.0 when None).
        tolerance: pH tolerance.
        target_ec: Target EC in uS/cm (phec; 300 when None).
        ec_tolerance: EC tolerance in uS/cm (phec).
        liquid: The liquid to pour (pour; ``agents.goals.DEFAULT_LIQUID`` when None).
        mass: Target mass in g (pour; 20 when None).

    Raises:
        ValueError: an unknown task or liquid (from :class:`Goal`).
    """
    if task in DEFAULT_TARGET_PH:
        ph = DEFAULT_TARGET_PH[task] if target is None else target
        if task == "ph":
            return Goal(task="ph", target_ph=ph, ph_tolerance=tolerance)
        return Goal(task="phec", target_ph=ph, ph_tolerance=tolerance, target_ec_us_cm=DEFAULT_TARGET_EC if target_ec is None else target_ec,
                    ec_tolerance_us_cm=ec_tolerance)
    return Goal(task=task, liquid=liquid, target_mass_g=DEFAULT_MASS_G if mass is None else mass)


def llm_endpoint(base_url: str, model: str, *, api_key_env: str = "OPENAI_API_KEY", timeout_s: float = 60.0, **policy: Any) -> dict[str, Any]:
    """The ``llm`` settings of a spec: an OpenAI-compatible endpoint, its key read from
    ``api_key_env``; ``policy``: more of the LLM policy's settings (mode, context_tokens, ...)."""
    return {"base_url": base_url, "model": model, "api_key": os.environ.get(api_key_env, ""), "timeout_s": timeout_s, **policy}


#: ``RunSpec.assistant`` when the person at the console answers requests for help (the console's
#: default; ``labconsole.runtime.assistance.ConsoleAssistant`` asks them).
CONSOLE_ASSISTANT = "console"


@dataclass(kw_only=True)
class Wiring:
    """What the wiring adds to any world's loop: which policy proposes (``planner`` or ``llm``,
    with its endpoint), the experience bank file, the MCAP recording."""

    policy: str = "planner"
    #: The LLM endpoint (``llm_endpoint``): base URL, model, key, timeout.
    llm: dict[str, Any] = field(default_factory=dict)
    memory: str | None = None
    record: str | None = None


@dataclass(kw_only=True)
class RunSpec(TrialConfig, Wiring):
    """Everything a trial run needs; what the CLI, the New-trial dialog and a continual run fill in.

    It extends the trial loop's ``TrialConfig`` (goal, method, seed, lab id, max steps, camera
    events ...) with the ``Wiring`` (policy and LLM endpoint, bank file, recording) and the lab:
    ``profile_seed`` its hidden profile, ``variants`` its conditions. The continual runs extend it
    in turn (``experiments.continual.EvolveConfig``).
    """

    seed: int = 1
    profile_seed: int = 0
    #: Lab conditions (``sim.variants.VARIANTS``) the bench is set up with, applied in order.
    variants: tuple[str, ...] = ()
    #: Who answers the agent's requests for help (``--assistant``): ``auto`` (a lab assistant
    #: does the jobs the bench supports), ``never`` (nobody), or :data:`CONSOLE_ASSISTANT` (the
    #: person at the console: a console trial only; ``labconsole.runtime.assistance``).
    assistant: str = "auto"
    #: An existing recording is never replaced silently: "new_name" records to NAME-2.mcap
    #: (and says so), "replace" is ``--force``, "error" refuses.
    record_if_exists: str = "new_name"

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["goal"] = self.goal.to_dict()
        return d

    def public_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` for what is written down (recordings, logs, JSON): no LLM key."""
        d = self.to_dict()
        if isinstance(d.get("llm"), dict):
            d["llm"] = {k: v for k, v in d["llm"].items() if k != "api_key"}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunSpec":
        """The spec back from :meth:`to_dict` (the lab process gets it this way)."""
        return cls(**{**d, "goal": Goal(**d["goal"]), "variants": tuple(d.get("variants") or ())})

    @classmethod
    def of(cls, spec: RunSpec, **changes: Any) -> Any:
        """A ``cls`` with every field it shares with ``spec``, and ``changes``: the plain trial
        spec inside an ``EvolveConfig`` (``RunSpec.of(cfg)``), or a run around a trial spec
        (``EvolveConfig.of(spec, trials=20)``)."""
        shared = {f.name for f in fields(cls)} & {f.name for f in fields(spec)}
        return cls(**{**{n: getattr(spec, n) for n in shared}, **changes})


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for dist in ("labevolver-console", "mujoco", "phreeqc", "duckdb", "mcap", "textual"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            pass
    return out


def recording_path(record: str, trial_id: str) -> Path:
    """``--record`` names a file (``*.mcap``) or a folder that collects one file per trial."""
    p = Path(record)
    if p.suffix == ".mcap":
        p.parent.mkdir(parents=True, exist_ok=True)
        return p
    p.mkdir(parents=True, exist_ok=True)
    return p / f"{trial_id}.mcap"


class Bench(LabInterface, Protocol):
    """The lab a Session holds: what the agent sees of it (``LabInterface``) and what the
    harness may ask besides (its hidden profile's id, its scene for the recording, closing it).
    ``sim.Lab`` and ``sim.benches.chemistry.ChemistryBench`` satisfy it."""

    profile: Any  # sim.profile.LabProfile: read by harnesses (drift, the sample), never by the agent

    @property
    def profile_id(self) -> str: ...

    def scene_mjcf(self) -> str: ...

    def close(self) -> None: ...


def open_lab(lab_id: str = "lab-1", profile_seed: int = 0, *, camera: bool = True, variants: tuple[str, ...] = ()) -> Bench:
    """The MuJoCo bench ``lab_id`` with its hidden profile, and the lab ``variants``
    (``sim.variants.VARIANTS``) applied to it in order."""
    from sim import Lab, LabCfg

    cfg = LabCfg(lab_id=lab_id, profile_seed=profile_seed, camera=camera)
    if variants:
        from sim.variants import apply_variants

        cfg = apply_variants(tuple(variants), cfg)
    return Lab(cfg)


def open_bank(path: str, **options: Any) -> ExperienceBank:
    """The experience bank file at ``path`` (created with its folder if missing; ``:memory:``
    for one that lives in this process). ``options`` go to ``memory.ExperienceBank``
    (``forgetting``, ``max_records``, ``merge``)."""
    from memory import ExperienceBank

    if path != ":memory:":
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    return ExperienceBank(path, **options)


def copy_bank(src: str | Path, dst: str | Path) -> None:
    """Copy an idle bank file and its write-ahead log: a consistent bank (DuckDB replays the log
    when the copy is opened), ~100x cheaper than ``ExperienceBank.snapshot``, which rewrites
    every table. Idle: between trials, when nothing writes to it."""
    import shutil

    shutil.copyfile(src, dst)
    wal, dst_wal = Path(f"{src}.wal"), Path(f"{dst}.wal")
    if wal.exists():
        shutil.copyfile(wal, dst_wal)
    else:
        dst_wal.unlink(missing_ok=True)


def lab_key(spec: RunSpec) -> tuple[Any, ...]:
    """What a Session is made of: two specs with the same key can share one (same lab, same bank)."""
    return (spec.lab_id, spec.profile_seed, tuple(spec.variants), spec.memory)


def after_trial_for(spec: RunSpec, bank: TrialBank | None, strategist: Extractor | None = None) -> AfterTrial | None:
    """What runs after a trial of ``spec``: the outer loop (``strategist``, the deterministic
    one when None, then the bank's maintain) for a method that keeps experience and has a bank;
    nothing otherwise."""
    from agents.methods import get_method

    if bank is None or not get_method(spec.method).experience:
        return None
    from agents.evolution.outer import OuterLoop
    from agents.evolution.strategist import Strategist

    return OuterLoop(strategist or Strategist(), bank)  # type: ignore[arg-type]


class Session:
    """A lab, an optional experience bank and the trials run on them (one process, one writer).

    The caller builds both and hands them in (``Session(lab, bank)``); :meth:`open` builds them
    from a spec. Closing the session closes both. ``cassette``: the cassette track every model
    request of the session's trials is recorded into or replayed from (``--llm-record``,
    ``--llm-replay``); the caller saves or checks the cassette.
    """

    def __init__(self, lab: Bench, bank: ExperienceBank | None = None, cassette: Track | None = None):
        self.lab, self.bank, self.cassette = lab, bank, cassette

    @classmethod
    def open(cls, spec: RunSpec, *, camera: bool = True, cassette: Track | None = None) -> "Session":
        """The spec's lab (``lab_id``, ``profile_seed``) and bank (``memory``; none when None)."""
        return cls(open_lab(spec.lab_id, spec.profile_seed, camera=camera, variants=spec.variants), open_bank(spec.memory) if spec.memory else None, cassette)

    def close(self) -> None:
        if self.bank is not None:
            self.bank.close()
        self.lab.close()

    def runner(self, spec: RunSpec, *, approver: Approver | None = None, subscribers: list[Subscriber] | None = None,
               control: TrialControl | None = None, strategist: Extractor | None = None,
               assistant: Assistant | None = None) -> tuple[TrialRunner, RecordingWriter | None]:
        """Build a trial runner; returns it with its recording writer (or None).

        ``strategist`` extracts experience after the trial (the deterministic one when None);
        ``assistant`` answers requests for help (the spec's ``assistant`` when None).
        """
        from agents.loop.assistance import assistant_for
        from agents.loop.trial import TrialRunner, new_trial_id

        if assistant is None and spec.assistant == CONSOLE_ASSISTANT:
            raise ValueError("assistant 'console' is the person at the console: only a console trial has one; use auto or never")
        from agents.policies import make_policy

        policy = make_policy(spec.policy, **spec.llm, cassette=self.cassette) if spec.policy == "llm" else make_policy(spec.policy)
        cfg = replace(spec, trial_id=spec.trial_id or new_trial_id(spec.goal.task, spec.seed), lab_profile_id=self.lab.profile_id,
                      sensor_samples=spec.sensor_samples or bool(spec.record))  # a recording keeps the instruments' own rate
        runner = TrialRunner(self.lab, policy, cfg, bank=self.bank, after=after_trial_for(spec, self.bank, strategist), approver=approver,
                             subscribers=subscribers, control=control, assistant=assistant or assistant_for(spec.assistant))
        writer = self._recorder(cfg) if spec.record else None
        if writer is not None:
            runner.stream.subscribe(writer.write)
        if self.bank is not None:
            # The trials row names its recording, so SQL can point into the MCAP file.
            runner.attach_records(self.bank, recording=str(writer.path) if writer is not None else None)
        return runner, writer

    def _recorder(self, spec: RunSpec) -> RecordingWriter:
        from recordings import RecordingWriter

        assert spec.record is not None and spec.trial_id is not None
        return RecordingWriter(
            recording_path(spec.record, spec.trial_id),
            metadata={"trial_id": spec.trial_id, "lab_profile_id": self.lab.profile_id, "task": spec.goal.task, "method": spec.method,
                      "policy": spec.policy, "seed": str(spec.seed), **{f"version.{k}": v for k, v in _versions().items()}},
            attachments={
                "scene.xml": ("application/xml", self.lab.scene_mjcf().encode()),
                "run_config.json": ("application/json", json.dumps(spec.public_dict(), indent=2, default=str).encode()),
            },
            if_exists=spec.record_if_exists,  # type: ignore[arg-type]
        )


class SessionCache:
    """The one Session a console (or its lab process) keeps across trials.

    Reused while the lab (id, hidden profile) and the bank file stay the same (:func:`lab_key`),
    so the bank stays open for the Memory screen and the lab's hidden profile stays the same
    across trials, as in a real lab; replaced, the old one closed, when either changes. A
    session handed in (tests) serves every trial and stays its owner's to close.
    """

    def __init__(self, given: Session | None = None) -> None:
        self.session: Session | None = given
        self._given = given is not None
        self._key: tuple[Any, ...] | None = None

    def get(self, spec: RunSpec) -> Session:
        key = lab_key(spec)
        if self.session is not None and (self._given or self._key == key):
            return self.session
        self.close()
        self.session, self._key = Session.open(spec), key
        return self.session

    @property
    def owns(self) -> bool:
        """Whether closing is this cache's job (not a session handed in)."""
        return self.session is not None and not self._given

    def close(self) -> None:
        """Close the session this cache made (a given one stays open)."""
        if self.owns:
            assert self.session is not None
            self.session.close()
        if not self._given:
            self.session, self._key = None, None


def run_trial(session: Session, spec: RunSpec, **kw: Any) -> TrialResult:
    """Run one trial to the end; the recording is closed even if the trial raises."""
    runner, writer = session.runner(spec, **kw)
    try:
        result = runner.run()
    except BaseException as exc:  # Ctrl-C or a crash mid-trial: the recording and bank say so
        from labconsole.interrupted import mark_interrupted

        mark_interrupted(runner, session.bank, exc)
        raise
    finally:
        if writer is not None:
            writer.close()
    if writer is not None:
        result.recording = str(writer.path)
    return result
