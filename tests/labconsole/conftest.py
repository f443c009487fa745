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
    from labconsole.wiring import Session

    session = Session()
    yield session
    session.close()


@pytest.fixture(scope="session")
def scripted_events() -> list[dict[str, Any]]:
    """A fixed event stream recorded once from the real lab (see data/make_trial_events.py)."""
    with (DATA / "ph_trial_events.jsonl").open() as f:
        return [json.loads(line) for line in f]
