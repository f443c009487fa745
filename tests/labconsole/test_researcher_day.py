"""A researcher's day at the command line: the defects of issue 26 that live outside the screens.

Each test runs the real program (``python -m labconsole.cli`` in a subprocess, this checkout)
or the real bank and lab, and fails for the one reason its name gives.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("LABCONSOLE_")}
    env.update(PYTHONPATH=str(REPO), XDG_DATA_HOME=str(tmp_path / "data"), XDG_CONFIG_HOME=str(tmp_path / "config"),
               MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), **extra)
    return env


def _cli(tmp_path: Path, *args: str, timeout: float = 120, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "labconsole.cli", *args], cwd=tmp_path, env=_env(tmp_path), capture_output=True,
                          text=True, timeout=timeout, **kw)


# ---------------------------------------------------------------------------------------- defect 2

def test_alfworld_help_lists_play(tmp_path):
    top = " ".join(_cli(tmp_path, "--help").stdout.split())
    assert "ALFWorld text games: setup, stream, eval, play" in top, top
    r = _cli(tmp_path, "alfworld", "--help")
    description = " ".join(r.stdout.split("positional arguments", 1)[0].split())
    assert r.returncode == 0 and "play" in description, description


def test_alfworld_play_into_a_pipe_ends_instead_of_spinning(tmp_path):
    pytest.importorskip("alfworld")
    data = os.environ.get("ALFWORLD_DATA", "")
    if not data or not Path(data).is_dir():
        pytest.skip("ALFWorld games not unpacked (labconsole alfworld setup)")
    env = _env(tmp_path, ALFWORLD_DATA=data)
    r = subprocess.run([sys.executable, "-m", "labconsole.cli", "alfworld", "play", "--max-steps", "5"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert r.returncode in (0, 3), r.stderr
    assert "not a terminal" in r.stderr and ("won" in r.stdout or "lost" in r.stdout), (r.stdout, r.stderr)


# ---------------------------------------------------------------------------------------- defect 7

def test_the_documented_lab_time_query_gives_each_methods_lab_time(tmp_path):
    from labconsole.app.example_queries import EXAMPLE_QUERIES
    from memory import ExperienceBank

    bank = tmp_path / "bank.duckdb"
    r = _cli(tmp_path, "run", "--task", "pour", "--seed", "1", "--memory", str(bank), "--headless", "--json")
    assert r.returncode == 0, r.stderr
    lab_time = json.loads(r.stdout)["lab_time_s"]
    sql = dict(EXAMPLE_QUERIES)["Success rate and lab time by method"]
    with ExperienceBank(str(bank), read_only=True) as b:
        columns, rows = b.sql(sql)
    mean = rows[0][columns.index("mean_lab_s")]
    assert mean is not None and abs(mean - lab_time) < 1e-6, rows


# ---------------------------------------------------------------------------------------- defect 8

def test_a_trial_interrupted_with_ctrl_c_is_marked_interrupted_in_the_recording_and_the_bank(tmp_path):
    from memory import ExperienceBank

    bank, rec = tmp_path / "bank.duckdb", tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "labconsole.cli", "run", "--task", "ph", "--seed", "1", "--memory", str(bank),
                             "--record", str(rec), "--headless"], cwd=tmp_path, env=_env(tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    # Interrupted once its progress shows step 3 (of ~40): a fixed sleep after the recording
    # appeared let a fast machine finish the trial first (exit 0, not 130).
    lines: list[str] = []
    midway = threading.Event()

    def read_progress() -> None:
        for line in proc.stderr:
            lines.append(line)
            if re.search(r"\bstep\s+3\b", line):
                midway.set()
        midway.set()  # the stream ended: the assertion below says why

    reader = threading.Thread(target=read_progress, daemon=True)
    reader.start()
    assert midway.wait(timeout=120), "no progress from the trial within 120 s"
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    reader.join(timeout=10)
    err = "".join(lines)
    assert proc.returncode == 130, err
    (path,) = rec.glob("*.mcap")
    info = _cli(tmp_path, "recordings", "info", str(path))
    assert "INTERRUPTED" in info.stdout and "closed normally" not in info.stdout, info.stdout
    as_json = json.loads(_cli(tmp_path, "recordings", "info", str(path), "--json").stdout)
    assert as_json["interrupted"] and not as_json["ended"]
    with ExperienceBank(str(bank), read_only=True) as b:
        _, rows = b.sql("SELECT success, metrics->>'interrupted' FROM trials")
    assert rows == [(None, "true")], rows


# ---------------------------------------------------------------------------------------- defect 12

def test_a_mistyped_memory_folder_is_refused_and_nothing_is_created(tmp_path):
    r = _cli(tmp_path, "run", "--memory", str(tmp_path / "no" / "such" / "dir" / "bank.duckdb"), "--headless", "--max-steps", "1")
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert "no such folder" in r.stderr and "mkdir -p" in r.stderr, r.stderr
    assert not (tmp_path / "no").exists()


def test_recording_into_an_unwritable_folder_says_it_is_not_writable(tmp_path):
    # /sys refuses new files even to root: the case a person without permission meets.
    r = _cli(tmp_path, "run", "--record", "/sys/labconsole-test/", "--headless", "--max-steps", "1")
    assert r.returncode == 1, r.stderr
    assert "cannot record into /sys/labconsole-test" in r.stderr and "does not exist" not in r.stderr, r.stderr


# ---------------------------------------------------------------------------------------- polish

def test_a_goal_flag_the_task_ignores_is_refused(tmp_path):
    r = _cli(tmp_path, "run", "--task", "ph", "--mass", "5", "--headless")
    assert r.returncode == 2 and "--mass is for --task pour" in r.stderr, r.stderr
    r = _cli(tmp_path, "plan", "--task", "pour", "--target", "5")
    assert r.returncode == 2 and "--target is for --task ph or phec" in r.stderr, r.stderr


def test_validate_of_one_good_line_says_the_line(tmp_path):
    (tmp_path / "one.jsonl").write_text('{"action": "observe", "args": {}}\n')
    r = _cli(tmp_path, "validate", "one.jsonl", "--scenario", "ph")
    assert "all 1 lines" not in r.stdout and "the 1 line would pass" in r.stdout, r.stdout


# ---------------------------------------------------------------------------------------- every trial kept

def test_headless_runs_record_only_when_asked(tmp_path):
    r = _cli(tmp_path, "run", "--task", "pour", "--seed", "1", "--headless", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["recording"] is None
    assert not (tmp_path / "data" / "labconsole" / "recordings").exists()


def test_plan_prints_the_bench_the_steps_and_an_estimate_without_moving_anything(tmp_path):
    r = _cli(tmp_path, "plan", "--task", "ph", "--target", "5", "--json")
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)
    assert {i["id"] for i in plan["labware"]} >= {"beaker", "probe", "rod"} and {x["reagent"] for x in plan["reagents"]} >= {"HCl", "NaOH"}
    actions = [s["action"]["action"] for s in plan["steps"]]
    assert actions[:2] == ["grasp", "stir"] and "dispense" in actions and "measure" in actions
    assert plan["first_pass_lab_time_s"] > 0 and "doses again" in plan["repeats"]
    text = _cli(tmp_path, "plan", "--task", "pour", "--liquid", "olive_oil").stdout
    assert "source_beaker" in text and "pour beaker 20 g" in text and "estimate" in text


# ---------------------------------------------------------------------------------------- defect 10

def test_the_readme_screenshot_shows_readable_events_not_python_dicts():
    import html
    import re

    svg = (REPO / "docs" / "images" / "console.svg").read_text()
    text = html.unescape(re.sub(r"<[^>]+>", "", svg)).replace("\xa0", " ")
    assert "dispatch " in text, "the screenshot should show the Events pane"
    assert "{'" not in text and "': " not in text, "raw Python dicts on the README's screenshot"


def test_docs_agents_reports_the_pour_the_program_does(tmp_path):
    doc = (REPO / "docs" / "agents.md").read_text()
    assert "48-51 g" not in doc and "| pour | labevolver | 5/5 |" in doc
    r = _cli(tmp_path, "run", "--task", "pour", "--seed", "1", "--headless", "--json")
    summary = json.loads(r.stdout)
    assert summary["success"] and abs(summary["final"]["mass_g"] - 20.0) <= 0.2, summary


# ---------------------------------------------------------------------------------------- the report

def test_the_report_of_a_recorded_trial_has_its_curves_tables_and_series(tmp_path):
    import csv

    from recordings import read_events

    r = _cli(tmp_path, "run", "--task", "pour", "--seed", "1", "--memory", str(tmp_path / "bank.duckdb"), "--record", str(tmp_path / "runs"),
             "--headless", "--json")
    summary = json.loads(r.stdout)
    out = tmp_path / "report"
    rep = _cli(tmp_path, "recordings", "report", summary["recording"], "--out", str(out))
    assert rep.returncode == 0, rep.stderr
    for name in ("report.md", "curves.png", "pour.png", "sensors.csv", "steps.csv"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "curves.png").read_bytes()[:4] == b"\x89PNG"
    md = (out / "report.md").read_text()
    assert f"# Trial {summary['trial_id']}: pour 20.00 g of water" in md and "**SUCCESS" in md
    assert "## Additions" in md and "## Gate verdicts" in md and "## Experience used" in md and "## What the trial changed in the bank" in md
    sensors = list(csv.reader((out / "sensors.csv").open()))
    recorded = [e for e in read_events(summary["recording"]) if e["type"] == "sensor"]
    assert sensors[0] == ["t_lab_s", "balance_g", "balance_stable", "ph", "ec_us_cm"] and len(sensors) - 1 == len(recorded)
    # the instruments' own rate: 10 readings a second of lab time, not one a step
    assert len(recorded) >= 9 * summary["lab_time_s"], (len(recorded), summary["lab_time_s"])
    steps = list(csv.reader((out / "steps.csv").open()))
    assert len(steps) - 1 == summary["steps"]


def test_a_report_lists_every_gate_block_with_its_remedy_and_marks_a_trial_without_an_end(tmp_path):
    from labconsole.trial_report import write_report
    from recordings import RecordingWriter

    events = [json.loads(line) for line in (REPO / "tests" / "labconsole" / "data" / "ph_trial_events.jsonl").open()]
    path = tmp_path / "cut.mcap"
    with RecordingWriter(path, metadata={"trial_id": events[0]["trial_id"]}) as w:
        for e in events:
            w.write(e)
    md = (write_report(path, tmp_path / "r").folder / "report.md").read_text()
    assert "NOT ENDED" in md
    assert "| 8 |" in md and "procedural/proc.nothing_held" in md and "grasp the right object first" in md, md
