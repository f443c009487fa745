"""Fixtures for the CLI tests: ``labconsole`` run as a person runs it, in a child process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest
from cli_testkit import Result

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def cli_env(tmp_path: Path) -> dict[str, str]:
    """No user bank, config or data directory leaks in; the child finds our packages."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("LABCONSOLE_")}
    env.update({"PYTHONPATH": str(REPO) + os.pathsep + env.get("PYTHONPATH", ""), "XDG_DATA_HOME": str(tmp_path / "xdg-data"),
                "XDG_CONFIG_HOME": str(tmp_path / "xdg-config"), "MUJOCO_GL": env.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1",
                "RERUN_ANALYTICS": "0"})
    return env


@pytest.fixture
def labconsole(cli_env: dict[str, str], tmp_path: Path) -> Callable[..., Result]:
    """``labconsole(*args)`` runs the command in ``tmp_path`` with stdout a pipe (not a terminal)."""

    def run(*args: str, timeout: float = 120, cwd: Path | None = None, env: dict[str, str] | None = None) -> Result:
        proc = subprocess.run([sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main())", *args],
                              cwd=cwd or tmp_path, env=env or cli_env, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
        return Result(proc.returncode, proc.stdout, proc.stderr)

    return run


@pytest.fixture
def small_bank(tmp_path: Path) -> Path:
    """A real experience bank file with a few hundred rows (every table read on open)."""
    from memory import Experience, ExperienceBank

    path = tmp_path / "bank.duckdb"
    with ExperienceBank(str(path)) as bank:
        bank.add_many([Experience(id=f"exp-{i:012x}", kind="strategy", task="ph", condition={"initial_ph": 7.0 + i / 100, "target_ph": 5.0},
                                  payload={"first_g": i / 10, "pad": "x" * 400}, text=f"record {i} " + "y" * 300, goal_text="bring the beaker to pH 5.0")
                       for i in range(300)])
    return path
