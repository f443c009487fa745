"""The one place that wires sim + agents + memory + recordings together for a trial.

:class:`RunSpec` is the one description of a trial run: the ``run`` command, the New-trial
dialog, the lab process and the continual runs (``experiments/continual.py`` holds one) all
build it, and :func:`goal_for` is the one way they turn a task and its values into a goal.
"""

from __future__ import annotations

import json
import os
import platform
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from agents.goals import Goal

if TYPE_CHECKING:  # the trial machinery loads with the first Session, not with the spec
    from agents.loop.trial import TrialControl, TrialResult, TrialRunner
    from agents.evolution.strategist import Strategist
    from agents.safety.approval import Approver

#: Goal values a person need not give (pH, uS/cm, g).
DEFAULT_TARGET_PH = {"ph": 5.0, "phec": 6.0}
DEFAULT_TARGET_EC = 300.0
DEFAULT_MASS_G = 20.0


def goal_for(task: str, *, target: float | None = None, tolerance: float = 0.2, target_ec: float | None = None,
             ec_tolerance: float = 30.0, liquid: str | None = "water", mass: float | None = None) -> Goal:
    """The goal of ``task`` with the values given and the defaults for the rest.

    Args:
        task: ``ph``, ``phec`` or ``pour``.
        target: Target pH (ph: 5.0, phec: 6.0 when None).
        tolerance: pH tolerance.
        target_ec: Target EC in uS/cm (phec; 300 when None).
        ec_tolerance: EC tolerance in uS/cm (phec).
        liquid: The liquid to pour (pour).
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
    return Goal(task=task, liquid=liquid or "water", target_mass_g=DEFAULT_MASS_G if mass is None else mass)


def llm_endpoint(base_url: str, model: str, *, api_key_env: str = "OPENAI_API_KEY", timeout_s: float = 60.0) -> dict[str, Any]:
    """The ``llm`` settings of a spec: an OpenAI-compatible endpoint, its key read from ``api_key_env``."""
    return {"base_url": base_url, "model": model, "api_key": os.environ.get(api_key_env, ""), "timeout_s": timeout_s}


@dataclass(kw_only=True)
class RunSpec:
    """Everything a trial run needs; what the CLI, the New-trial dialog and a continual run fill in.

    ``goal``, ``method``, ``seed`` and ``max_steps`` go to the trial loop's ``TrialConfig``;
    ``policy`` and ``llm`` choose the Operator; ``lab_id`` and ``profile_seed`` the lab (its
    hidden profile), ``memory`` the experience bank file, ``record`` the MCAP recording.
    """

    goal: Goal
    method: str = "labevolver"
    policy: str = "planner"
    seed: int = 1
    lab_id: str = "lab-1"
    profile_seed: int = 0
    memory: str | None = None
    record: str | None = None
    #: An existing recording is never replaced silently: "new_name" records to NAME-2.mcap
    #: (and says so), "replace" is ``--force``, "error" refuses.
    record_if_exists: str = "new_name"
    camera_events: bool = True
    llm: dict[str, Any] = field(default_factory=dict)
    max_steps: int = 120

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["goal"] = self.goal.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunSpec":
        """The spec back from :meth:`to_dict` (the lab process gets it this way)."""
        return cls(**{**d, "goal": Goal(**d["goal"])})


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


class Session:
    """A lab, an optional experience bank and the trials run on them (one process, one writer)."""

    def __init__(self, lab_id: str = "lab-1", profile_seed: int = 0, memory: str | None = None, camera: bool = True):
        from sim import Lab, LabCfg

        self.lab = Lab(LabCfg(lab_id=lab_id, profile_seed=profile_seed, camera=camera))
        self.bank = None
        if memory:
            from memory import ExperienceBank

            Path(memory).parent.mkdir(parents=True, exist_ok=True)
            self.bank = ExperienceBank(memory)

    def close(self) -> None:
        if self.bank is not None:
            self.bank.close()
        self.lab.close()

    def runner(self, spec: RunSpec, *, approver: Approver | None = None, subscribers: list[Callable[[dict[str, Any]], None]] | None = None, control: TrialControl | None = None,
               strategist: Strategist | None = None) -> tuple[TrialRunner, Any]:
        """Build a trial runner; returns it with its recording writer (or None).

        ``strategist`` extracts experience after the trial (the deterministic one when None).
        """
        from agents.loop.trial import TrialConfig, TrialRunner, new_trial_id
        from agents.methods import get_method
        from agents.policies import make_policy

        policy = make_policy(spec.policy, **spec.llm) if spec.policy == "llm" else make_policy(spec.policy)
        trial_id = new_trial_id(spec.goal.task, spec.seed)
        cfg = TrialConfig(goal=spec.goal, method=get_method(spec.method), seed=spec.seed, lab_id=spec.lab_id, lab_profile_id=self.lab.profile_id, camera_events=spec.camera_events, trial_id=trial_id, max_steps=spec.max_steps,
                          sensor_samples=bool(spec.record))  # a recording keeps the instruments' own rate
        runner = TrialRunner(self.lab, policy, cfg, bank=self.bank, strategist=strategist, approver=approver, subscribers=subscribers, control=control)
        writer = None
        if spec.record:
            from recordings import RecordingWriter

            path = recording_path(spec.record, trial_id)
            writer = RecordingWriter(
                path,
                metadata={"trial_id": trial_id, "lab_profile_id": self.lab.profile_id, "task": spec.goal.task, "method": spec.method, "policy": spec.policy, "seed": str(spec.seed), **{f"version.{k}": v for k, v in _versions().items()}},
                attachments={
                    "scene.xml": ("application/xml", self.lab.scene_mjcf().encode()),
                    "run_config.json": ("application/json", json.dumps(spec.to_dict(), indent=2, default=str).encode()),
                },
                if_exists=spec.record_if_exists,  # type: ignore[arg-type]
            )
            runner.stream.subscribe(writer.write)
        if self.bank is not None:
            # The trials row names its recording, so SQL can point into the MCAP file.
            runner.attach_records(self.bank, recording=str(writer.path) if writer is not None else None)
        return runner, writer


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
