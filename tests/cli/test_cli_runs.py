"""Headless runs as a person types them: exit codes, stdout not a terminal, recordings never
overwritten, the default bank of bare ``labconsole``, evolve's plot and windows."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from cli_testkit import no_traceback

SHORT = ("--max-steps", "3", "--no-camera-events")


def test_run_json_into_a_pipe_without_headless_runs_headless_and_prints_json(labconsole):
    r = labconsole("run", "--json", *SHORT)  # stdout is a pipe here, as in `> out.json`
    no_traceback(r)
    summary = json.loads(r.out)
    assert summary["steps"] == 3
    assert "\x1b[" not in r.out


def test_run_without_json_or_headless_into_a_pipe_says_it_runs_headless(labconsole):
    r = labconsole("run", *SHORT)
    assert "stdout is not a terminal, so the trial runs headless" in r.err
    assert "success" in r.out


def test_a_headless_trial_that_misses_its_goal_exits_3_and_says_so(labconsole):
    r = labconsole("run", "--headless", "--json", *SHORT)
    assert json.loads(r.out)["success"] is False
    assert r.rc == 3 and "goal not reached" in r.err


def test_record_to_an_existing_file_keeps_it_and_records_to_a_new_name(labconsole, tmp_path):
    first = labconsole("run", "--headless", "--json", "--record", "r.mcap", *SHORT)
    original = (tmp_path / "r.mcap").read_bytes()
    second = labconsole("run", "--headless", "--json", "--record", "r.mcap", "--seed", "2", *SHORT)
    no_traceback(second)
    assert json.loads(first.out)["recording"] == "r.mcap"
    assert json.loads(second.out)["recording"] == "r-2.mcap"
    assert "r.mcap exists and was kept; this trial is recorded to r-2.mcap" in second.err
    assert (tmp_path / "r.mcap").read_bytes() == original
    forced = labconsole("run", "--headless", "--json", "--record", "r.mcap", "--force", "--seed", "3", *SHORT)
    assert json.loads(forced.out)["recording"] == "r.mcap" and (tmp_path / "r.mcap").read_bytes() != original


def test_two_runs_on_one_recording_path_at_once_keep_both(cli_env, tmp_path):
    cmd = [sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main())", "run", "--headless", "--json", "--record", "r.mcap", *SHORT]
    procs = [subprocess.Popen([*cmd, "--seed", str(seed)], cwd=tmp_path, env=cli_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for seed in (3, 4)]
    outs = [p.communicate(timeout=180) for p in procs]
    paths = sorted(json.loads(out)["recording"] for out, _ in outs)
    assert paths == ["r-2.mcap", "r.mcap"]
    from recordings import recording_info

    trials = {recording_info(tmp_path / p)["trial_id"] for p in paths}
    assert len(trials) == 2  # two trials, two files


def test_bare_labconsole_uses_the_default_bank_under_the_data_directory(cli_env, tmp_path):
    # Bare `labconsole` opens the console; with stdout a pipe it runs the same trial headless.
    proc = subprocess.run([sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main([]))"], cwd=tmp_path, env=cli_env,
                          capture_output=True, text=True, timeout=240, stdin=subprocess.DEVNULL)
    bank = Path(cli_env["XDG_DATA_HOME"]) / "labconsole" / "bank.duckdb"
    assert bank.exists(), proc.stderr[-2000:]
    assert "memory" in proc.stderr and str(bank) in proc.stderr  # it says where it learns
    from memory import ExperienceBank

    with ExperienceBank(str(bank), read_only=True) as b:
        assert b.stats()["trials"] == 1


def test_default_bank_follows_xdg_data_home_then_home(monkeypatch, tmp_path):
    from labconsole.commands._checks import default_bank_argv, default_bank_path

    monkeypatch.delenv("LABCONSOLE_MEMORY", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert default_bank_argv() == ["--memory", str(tmp_path / "labconsole" / "bank.duckdb")]
    monkeypatch.delenv("XDG_DATA_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_bank_path() == tmp_path / "home" / ".local" / "share" / "labconsole" / "bank.duckdb"
    monkeypatch.setenv("LABCONSOLE_MEMORY", "mine.duckdb")
    assert default_bank_argv() == []  # run's own default ($LABCONSOLE_MEMORY) wins


def test_evolve_plot_writes_a_png(labconsole, tmp_path):
    r = labconsole("evolve", "--lab", "chemistry", "--trials", "2", "--plot", "curve.png", "--quiet", "--json", timeout=240)
    no_traceback(r)
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(r.out)["plot"] == "curve.png"


def test_evolve_refuses_a_plot_it_cannot_write_before_any_trial(labconsole, tmp_path):
    for name, says in (("curve.txt", "ending in .png"), ("nodir/c.png", "folder nodir does not exist")):
        r = labconsole("evolve", "--lab", "chemistry", "--trials", "2", "--plot", name, "--quiet")
        assert r.rc == 2 and says in r.err, r.err
    assert not (tmp_path / "curve.txt").exists()


def test_evolve_windows_never_overlap_silently(labconsole):
    r = labconsole("evolve", "--lab", "chemistry", "--trials", "2", "--quiet", "--json", timeout=240)
    assert "would make the first and last windows share trials; using windows of 1" in r.err
    assert json.loads(r.out)["summary"]["window"] == 1


def test_window_is_at_most_half_the_trials():
    from labconsole.commands.evolve import effective_window

    assert [effective_window(20, n) for n in (1, 2, 3, 10, 40, 100)] == [1, 1, 1, 5, 20, 20]
