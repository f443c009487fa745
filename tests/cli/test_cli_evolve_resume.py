"""Issue 25: a killed ``evolve`` goes on after its last finished trial when the same command runs
again with the same bank, and the trial it was killed in is marked interrupted, not left with
success NULL. A real SIGKILL (and a SIGTERM) of the command's process."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_testkit import no_traceback

EVOLVE = ["evolve", "--lab", "chemistry", "--trials", "4", "--seed", "1", "--memory", "bank.duckdb", "--quiet", "--json", "--window", "1"]
#: Fields of a curve row that are the same in every run of the plan (no wall times, no ids).
STABLE = ("trial", "seed", "target_ph", "initial_ph", "success", "additions", "pours", "gate_intercepts", "lab_time_s",
          "first_dose_error_ph", "final_ph", "retrieved", "used", "extracted", "memory_size", "drift")


def _start(cli_env, cwd: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main())", *EVOLVE, *extra],
                            cwd=cwd, env=cli_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def _wait_inside_trial(proc: subprocess.Popen, cwd: Path, finished: int, timeout_s: float = 300) -> None:
    """Until ``finished`` trials are in the stream file and the next trial's recording has grown
    past its start (its trials row is in the bank by then), so a kill lands inside that trial."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        stream = cwd / "s.jsonl"
        lines = len(stream.read_text().splitlines()) if stream.exists() else 0
        recordings = sorted((cwd / "rec").glob("*.mcap"), key=lambda p: p.stat().st_mtime) if (cwd / "rec").exists() else []
        if lines == finished and len(recordings) == finished + 1 and recordings[-1].stat().st_size > 20_000:
            return
        assert lines <= finished, "the run went past the trial to kill it in"
        time.sleep(0.05)
    raise AssertionError("the run did not reach the trial to kill it in")


def _trials(bank: Path) -> list[tuple[int, bool | None, dict]]:
    from memory import ExperienceBank

    with ExperienceBank(str(bank), read_only=True) as b:
        _, rows = b.sql("SELECT seed, success, metrics FROM trials ORDER BY seed, started_at")
    return [(int(seed) - 100_000, success, json.loads(metrics) if isinstance(metrics, str) else (metrics or {})) for seed, success, metrics in rows]


def _curve(out: str) -> list[dict]:
    return [{k: row.get(k) for k in STABLE} for row in json.loads(out)["curve"]]


@pytest.mark.slow
def test_a_killed_evolve_goes_on_after_its_last_finished_trial(cli_env, tmp_path):
    killed, whole = tmp_path / "killed", tmp_path / "whole"
    killed.mkdir(), whole.mkdir()
    proc = _start(cli_env, killed, "--record", "rec", "--stream", "s.jsonl")
    _wait_inside_trial(proc, killed, finished=2)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    rows = _trials(killed / "bank.duckdb")
    # Trials 1 and 2 ended; the kill landed inside trial 3, whose row never ended.
    assert [(n, s is not None) for n, s, _ in rows] == [(1, True), (2, True), (3, False)], rows

    again = subprocess.run([sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main())", *EVOLVE],
                           cwd=killed, env=cli_env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "Traceback" not in again.stderr
    assert "going on at trial 3" in again.stderr and "marked interrupted" in again.stderr, again.stderr
    out = json.loads(again.stdout)
    assert out["resumed_after"] == 2 and [r["trial"] for r in out["curve"]] == [3, 4]

    rows = _trials(killed / "bank.duckdb")
    assert all(s is not None or m.get("interrupted") for _, s, m in rows), "every row ended or is marked interrupted"
    assert [n for n, _, m in rows if not m.get("interrupted")] == [1, 2, 3, 4], "each trial of the plan finished exactly once"
    assert [(n, s) for n, s, m in rows if m.get("interrupted")] == [(3, None)]

    # The trials the resumed run ran are the ones an uninterrupted run runs.
    uninterrupted = subprocess.run([sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main())", *EVOLVE],
                                   cwd=whole, env=cli_env, capture_output=True, text=True, timeout=600)
    assert uninterrupted.returncode == 0, uninterrupted.stderr[-3000:]
    assert _curve(again.stdout) == _curve(uninterrupted.stdout)[2:]

    done = subprocess.run([sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main())", *EVOLVE],
                          cwd=killed, env=cli_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "holds all 4 trials of this run already" in done.stderr and "--start 5" in done.stderr, done.stderr


def test_a_terminated_evolve_marks_its_trial_interrupted_at_once(cli_env, tmp_path):
    proc = _start(cli_env, tmp_path, "--record", "rec", "--stream", "s.jsonl")
    _wait_inside_trial(proc, tmp_path, finished=0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    rows = _trials(tmp_path / "bank.duckdb")
    assert [(n, s, m.get("interrupted")) for n, s, m in rows] == [(1, None, True)], rows
    # An interrupted trial is not a finished one: the next run starts at it again.
    from labconsole.experiments.continual import EvolveConfig
    from labconsole.experiments.resume import resume_point, run_in_bank
    from memory import ExperienceBank

    cfg = EvolveConfig.for_task("ph", trials=4, seed=1, memory=str(tmp_path / "bank.duckdb"))
    with ExperienceBank(cfg.memory, read_only=True) as bank:
        found = run_in_bank(bank, cfg)
    assert (found.finished, found.unfinished) == ((), ())
    assert resume_point(found, cfg, start_given=False).first_trial == 1


def test_a_gap_or_another_plan_is_refused_naming_start(labconsole, tmp_path):
    from labconsole.experiments.continual import EvolveConfig
    from labconsole.experiments.resume import RunInBank, resume_point

    cfg = EvolveConfig.for_task("ph", trials=10, seed=1)
    gap = resume_point(RunInBank((1, 2, 4), (), ()), cfg, start_given=False)
    assert gap.refusal and "--start" in gap.refusal and "not 3" in gap.refusal
    other = resume_point(RunInBank((), (), (1,)), cfg, start_given=False)
    assert other.refusal and "another goal" in other.refusal and "--start" in other.refusal
    clash = resume_point(RunInBank((1, 2), (), ()), cfg, start_given=True)
    assert clash.refusal and "--start 3" in clash.refusal
    chosen = resume_point(RunInBank((1, 2), (), ()), EvolveConfig.for_task("ph", trials=5, seed=1, first_trial=3), start_given=True)
    assert chosen.refusal is None and (chosen.first_trial, chosen.trials) == (3, 5)
    on = resume_point(RunInBank((1, 2, 3), ("t-4",), ()), cfg, start_given=False)
    assert (on.first_trial, on.trials, on.unfinished, on.refusal) == (4, 7, ("t-4",), None)
    fresh = resume_point(RunInBank((), (), ()), cfg, start_given=False)
    assert (fresh.first_trial, fresh.trials, fresh.resumed) == (1, 10, False)


def test_start_below_one_is_refused(labconsole):
    r = labconsole("evolve", "--lab", "chemistry", "--trials", "1", "--start", "0", "--quiet")
    assert r.rc == 2 and "--start must be at least 1" in r.err
    no_traceback(r)
