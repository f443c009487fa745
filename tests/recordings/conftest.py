"""Fixtures for the recordings tests: a small, deterministic synthetic trial and its recording."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from recordings import RecordingWriter
from recordings.synthetic import synthetic_frames, synthetic_trial

REPO = Path(__file__).resolve().parents[2]
METADATA = {"trial_id": "ph-s1-test", "lab_profile_id": "lab-a", "seed": 1}
ATTACHMENTS = {"scene.xml": ("application/xml", b"<mujoco model='lab'/>"),
               "run_config.json": ("application/json", b'{"method": "labevolver"}')}


@pytest.fixture(scope="session")
def frames() -> list[dict]:
    return synthetic_frames(width=64, height=48, count=3, seed=1)


@pytest.fixture(scope="session")
def trial_events(frames) -> list[dict]:
    # Two steps: ~200 events, ~100 camera frames; t_wall fixed for determinism.
    return list(synthetic_trial(steps=2, seed=1, trial_id="ph-s1-test", frames=frames,
                                t_wall0=1_765_612_345.0))


@pytest.fixture(scope="session")
def recording(tmp_path_factory, trial_events) -> tuple[Path, list[int]]:
    """A closed recording and the file size after each write() (the acknowledged bytes)."""
    path = tmp_path_factory.mktemp("rec") / "trial.mcap"
    sizes = []
    with RecordingWriter(path, METADATA, ATTACHMENTS) as writer:
        for event in trial_events:
            writer.write(event)
            sizes.append(os.path.getsize(path))
    return path, sizes


@pytest.fixture
def subprocess_env() -> dict[str, str]:
    """Environment for child processes: our packages importable, Rerun analytics off."""
    return {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
            "RERUN_ANALYTICS": "0", "PYTHONUNBUFFERED": "1", "PATH": os.path.dirname(sys.executable)
            + os.pathsep + os.environ.get("PATH", "")}
