"""The package boundaries of docs/contracts.md hold: checked by importing in a fresh interpreter
(what actually loads) and by import-linter (what the code could import)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

OURS = {"sim", "agents", "memory", "recordings", "labconsole"}


def _loaded_after(import_stmt: str) -> set[str]:
    code = f"import sys, json\n{import_stmt}\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize(
    ("stmt", "forbidden"),
    [
        ("import agents.loop.trial, agents.safety.gate, agents.perception.observer, agents.policies.planner, agents.evolution.strategist", {"sim", "recordings", "labconsole", "textual", "mujoco"}),
        ("import sim; import sim.lab", {"agents", "memory", "recordings", "labconsole", "textual"}),
        ("import memory", {"sim", "agents", "recordings", "labconsole", "textual"}),
        ("import recordings", {"sim", "agents", "memory", "labconsole", "textual", "rerun"}),
        ("import labconsole.session, labconsole.commands.run", {"textual"}),
    ],
)
def test_package_loads_nothing_it_must_not(stmt: str, forbidden: set[str]) -> None:
    loaded = _loaded_after(stmt)
    assert not (loaded & forbidden), f"{stmt!r} loaded {sorted(loaded & forbidden)}"


def test_import_linter_contracts_are_kept() -> None:
    exe = shutil.which("lint-imports") or str(__import__("pathlib").Path(sys.executable).with_name("lint-imports"))
    out = subprocess.run([exe], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "broken" in out.stdout and "0 broken" in out.stdout
