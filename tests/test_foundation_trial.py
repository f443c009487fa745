"""The whole loop end to end: a seeded headless pH trial reaches its target, its recording reads
back with the reference MCAP reader, and the CLI prints the contract's JSON summary."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from agents.goals import Goal
from labconsole.session import RunSpec, Session, open_bank, open_lab, run_trial

CONTRACT_KEYS = {"trial_id", "task", "method", "policy", "success", "additions", "gate_intercepts", "lab_time_s", "wall_time_s", "final", "recording"}


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    s = Session(open_lab(), open_bank(str(tmp_path_factory.mktemp("bank") / "bank.duckdb")))
    yield s
    s.close()


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_headless_ph_trial_reaches_ph_5_from_a_seeded_lab(session, seed, tmp_path):
    result = run_trial(session, RunSpec(goal=Goal(task="ph", target_ph=5.0), method="inner", seed=seed, camera_events=False))
    assert result.success, result.to_dict()
    assert abs(result.final["ph"] - 5.0) <= 0.2
    # Judged on the agent's measurement; the simulator agrees within the meter's error.
    assert abs(session.lab.truth()["vessels"]["beaker"]["ph"] - 5.0) <= 0.3


def test_trial_recording_reads_back_with_the_mcap_reader(session, tmp_path):
    result = run_trial(session, RunSpec(goal=Goal(task="ph", target_ph=5.0), method="labevolver", seed=1, record=str(tmp_path)))
    path = Path(result.recording)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic for ch in summary.channels.values()}
        messages = list(reader.iter_messages())
    assert any(t.endswith("trial.start") for t in topics) and any(t.endswith("trial.end") for t in topics)
    assert "/camera/rgb" in topics
    end = [json.loads(m.data) for _, ch, m in messages if ch.topic.endswith("trial.end")]
    assert end and end[0]["data"]["trial_id"] == result.trial_id


def test_cli_headless_json_summary_has_the_contract_keys(tmp_path):
    cmd = [sys.executable, "-m", "labconsole.cli", "run", "--task", "ph", "--target", "5.0", "--seed", "1", "--memory", str(tmp_path / "m.duckdb"), "--record", str(tmp_path / "t.mcap"), "--headless", "--json", "--max-steps", "12"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    # 12 steps do not reach the goal: `labconsole run` exits 3 (goal not reached), still with its summary.
    assert out.returncode == 3, out.stderr[-2000:]
    lines = [line for line in out.stdout.splitlines() if line.strip()]
    assert len(lines) == 1, "stdout must hold exactly one JSON object; progress goes to stderr"
    summary = json.loads(lines[0])
    assert CONTRACT_KEYS <= set(summary)
    assert summary["recording"] == str(tmp_path / "t.mcap") and Path(summary["recording"]).exists()
    assert "step" in out.stderr


def test_the_banks_trials_row_names_the_recording_the_trial_wrote(tmp_path):
    cmd = [sys.executable, "-m", "labconsole.cli", "run", "--task", "ph", "--seed", "2", "--memory", str(tmp_path / "m.duckdb"),
           "--record", str(tmp_path / "t.mcap"), "--headless", "--json", "--max-steps", "3", "--no-camera-events"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode in (0, 3), out.stderr[-2000:]
    trial_id = json.loads(out.stdout)["trial_id"]
    sql = subprocess.run([sys.executable, "-m", "labconsole.cli", "sql", "SELECT trial_id, recording FROM trials", "--memory", str(tmp_path / "m.duckdb"), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert sql.returncode == 0, sql.stderr
    assert json.loads(sql.stdout) == [{"trial_id": trial_id, "recording": str(tmp_path / "t.mcap")}]
