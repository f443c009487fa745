"""Fixtures for the console tests: no user config, a real lab session, the scripted event feed."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterator

import pytest

DATA = Path(__file__).with_name("data")


@pytest.fixture(autouse=True)
def console_env(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """The user's own config, keymap, theme or speed must never leak into a test."""
    home = tmp_path_factory.mktemp("config")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home))
    monkeypatch.setenv("LABCONSOLE_CONFIG", str(home / "absent-config.toml"))
    monkeypatch.setenv("LABCONSOLE_KEYMAP", str(home / "absent-keymap.toml"))
    for name in ("LABCONSOLE_THEME", "LABCONSOLE_SPEED", "LABCONSOLE_MEMORY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))


@pytest.fixture(scope="session")
def lab_session() -> Iterator[Any]:
    """One real embedded lab for the Pilot tests (each trial resets it)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from labconsole.session import Session, open_lab

    session = Session(open_lab())
    yield session
    session.close()


@pytest.fixture(scope="session")
def scripted_events() -> list[dict[str, Any]]:
    """A fixed event stream recorded once from the real lab (see data/make_trial_events.py)."""
    with (DATA / "ph_trial_events.jsonl").open() as f:
        return [json.loads(line) for line in f]


@pytest.fixture
def memory_bank(tmp_path: Path) -> Path:
    """A small bank file with three fixed records; one was downvoted (so it has a history)."""
    from memory import Experience, ExperienceBank

    path = tmp_path / "bank.duckdb"
    records = [
        Experience(id="exp-00000000000a", kind="strategy", task="ph", condition={"initial_ph": 7.3, "target_ph": 5.0}, payload={"first_g": 0.47}, text="from pH 7.3 add ~0.47 g HCl first, then re-measure", goal_text="bring the beaker to pH 5.0"),
        Experience(id="exp-00000000000b", kind="skill", task="ph", condition={"reagent": "HCl", "lab_id": "lab-1"}, payload={"k": 0.94}, text="In lab-1, HCl acts as 0.0940 M", goal_text="bring the beaker to pH 5.0"),
        Experience(id="exp-00000000000c", kind="safety", task="ph", condition={"reagent": "NaOH"}, payload={"code": "phys.overflow"}, text="never pour more than the beaker holds", goal_text="bring the beaker to pH 5.0"),
    ]
    with ExperienceBank(str(path)) as bank:
        bank.add_many(records)
        bank.feedback(["exp-00000000000b"], vote=-1, reason="human veto: test")
    return path


@pytest.fixture
def recording(tmp_path: Path, scripted_events: list[dict[str, Any]]) -> tuple[Path, list[dict[str, Any]]]:
    """The scripted events written as an MCAP recording, and the events."""
    from recordings import RecordingWriter

    path = tmp_path / "trial.mcap"
    writer = RecordingWriter(path, metadata={"trial_id": scripted_events[0]["trial_id"]})
    for e in scripted_events:
        writer.write(e)
    writer.close()
    return path, scripted_events
