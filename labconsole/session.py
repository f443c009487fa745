"""The one place that wires sim + agents + memory + recordings together for a trial."""

from __future__ import annotations

import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from agents.safety.approval import Approver
from agents.goals import Goal
from agents.methods import get_method
from agents.policies import make_policy
from agents.loop.trial import TrialConfig, TrialControl, TrialResult, TrialRunner, new_trial_id


@dataclass(kw_only=True)
class RunSpec:
    """Everything a trial run needs; what the CLI and the New-trial dialog fill in."""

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
        d = dict(self.__dict__)
        d["goal"] = self.goal.to_dict()
        return d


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

    def runner(self, spec: RunSpec, *, approver: Approver | None = None, subscribers: list[Callable[[dict[str, Any]], None]] | None = None, control: TrialControl | None = None) -> tuple[TrialRunner, Any]:
        """Build a trial runner; returns it with its recording writer (or None)."""
        policy = make_policy(spec.policy, **spec.llm) if spec.policy == "llm" else make_policy(spec.policy)
        trial_id = new_trial_id(spec.goal.task, spec.seed)
        cfg = TrialConfig(goal=spec.goal, method=get_method(spec.method), seed=spec.seed, lab_id=spec.lab_id, lab_profile_id=self.lab.profile_id, camera_events=spec.camera_events, trial_id=trial_id, max_steps=spec.max_steps)
        runner = TrialRunner(self.lab, policy, cfg, bank=self.bank, approver=approver, subscribers=subscribers, control=control)
        if self.bank is not None:
            runner.attach_records(self.bank)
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
        return runner, writer


def run_trial(session: Session, spec: RunSpec, **kw: Any) -> TrialResult:
    """Run one trial to the end; the recording is closed even if the trial raises."""
    runner, writer = session.runner(spec, **kw)
    try:
        result = runner.run()
    finally:
        if writer is not None:
            writer.close()
    if writer is not None:
        result.recording = str(writer.path)
    return result
