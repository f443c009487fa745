"""Errors instead of tracebacks: each a command a new user might type, run as a child process."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_testkit import no_traceback

SHORT = ("--headless", "--max-steps", "3", "--no-camera-events")


def test_a_text_file_as_memory_is_refused_by_run_and_evolve_without_a_traceback(labconsole, tmp_path):
    (tmp_path / "notdb.txt").write_text("hi\n")
    for args in (("run", "--memory", "notdb.txt", "--headless", "--json"), ("evolve", "--memory", "notdb.txt", "--trials", "1", "--lab", "chemistry", "--quiet")):
        r = labconsole(*args)
        no_traceback(r)
        assert r.rc == 1 and "notdb.txt is not an experience bank" in r.err, r.err
        assert r.out == ""
    assert (tmp_path / "notdb.txt").read_text() == "hi\n"


def test_a_bank_held_by_another_process_names_its_pid_and_the_wal(labconsole, tmp_path, cli_env):
    bank = tmp_path / "b.duckdb"
    holder = subprocess.Popen([sys.executable, "-c", f"import duckdb, sys, time; c = duckdb.connect({str(bank)!r}); c.execute('CREATE TABLE t (x INT)'); print('ready', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True, env=cli_env)
    try:
        assert holder.stdout.readline().strip() == "ready"
        r = labconsole("run", "--memory", "b.duckdb", *SHORT)
    finally:
        holder.kill()
        holder.wait()
    no_traceback(r)
    assert r.rc == 1
    assert f"process {holder.pid}" in r.err, r.err
    assert "b.duckdb.wal" in r.err and "Wait for that process" in r.err and "ExperienceBank" not in r.err


def test_a_checksum_damaged_bank_is_refused_before_the_trial_and_left_as_it_was(labconsole, small_bank):
    data = bytearray(small_bank.read_bytes())
    for off in range(12288 + 100, len(data), 262144):  # past the headers: data blocks
        data[off:off + 64] = bytes(b ^ 0xFF for b in data[off:off + 64])
    small_bank.write_bytes(bytes(data))
    before = small_bank.read_bytes()
    for args in (("memory", "stats", "--memory", str(small_bank)), ("run", "--memory", str(small_bank), *SHORT)):
        r = labconsole(*args)
        no_traceback(r)
        assert r.rc == 1 and "is damaged" in r.err and "Restore it from a copy" in r.err, r.err
    assert small_bank.read_bytes() == before  # nothing written to a broken file
    assert not Path(str(small_bank) + ".wal").exists()


def test_a_truncated_bank_fails_at_the_start_not_at_the_end_of_the_trial(labconsole, small_bank):
    data = small_bank.read_bytes()
    small_bank.write_bytes(data[: len(data) // 2])
    t0 = time.monotonic()
    r = labconsole("run", "--memory", str(small_bank), *SHORT)
    no_traceback(r)
    assert r.rc == 1 and "is damaged" in r.err, r.err
    assert "trial " not in r.err  # no trial started
    assert time.monotonic() - t0 < 30


@pytest.mark.parametrize("args, says", [
    (("--target", "15"), "target pH 15.0 is not a pH: give a value between 2.2 and 11.8"),
    (("--target", "-3"), "target pH -3.0 is not a pH"),
    (("--target", "1.0"), "target pH 1.0 is out of reach: this bench's 0.01 M acid and base reach pH 2.2..11.8"),
    (("--tolerance", "-1"), "pH tolerance -1.0 is out of range: give 0.01..2.0"),
    (("--task", "pour", "--mass", "-5"), "target mass -5.0 g is out of range: give more than 0 and at most 200 g"),
    (("--task", "pour", "--liquid", "mercury"), "water, sucrose_50, olive_oil"),
    (("--task", "phec", "--target-ec", "-10"), "target EC -10.0 uS/cm is out of range"),
])
def test_goal_values_out_of_range_are_refused_with_the_valid_range_before_a_trial(labconsole, args, says):
    r = labconsole("run", *args, "--headless", "--json")
    no_traceback(r)
    assert r.rc == 2 and says in r.err, r.err
    assert r.out == "" and "trial " not in r.err


def test_evolve_refuses_an_unreachable_target_too(labconsole):
    r = labconsole("evolve", "--target", "15", "--trials", "2", "--lab", "chemistry", "--quiet")
    assert r.rc == 2 and "is not a pH" in r.err


def test_record_to_an_unwritable_path_is_one_clear_line(labconsole, tmp_path):
    target = "/proc/x.mcap" if os.path.isdir("/proc") else str(tmp_path / "missing" / "\0x.mcap")
    r = labconsole("run", "--record", target, *SHORT)
    no_traceback(r)
    assert r.rc == 1 and ("cannot create recording" in r.err or "cannot record into" in r.err), r.err  # checked before the lab starts, or by the writer


def test_export_rerun_into_a_missing_folder_says_so(labconsole, tmp_path):
    from recordings.synthetic import synthetic_trial
    from recordings import RecordingWriter

    with RecordingWriter(tmp_path / "r.mcap") as w:
        for e in synthetic_trial(steps=1, seed=0, trial_id="t"):
            w.write(e)
    r = labconsole("recordings", "export-rerun", "r.mcap", "-o", "nodir/x.rrd")
    no_traceback(r)
    assert r.rc == 1 and "folder nodir does not exist" in r.err
    assert not (tmp_path / "nodir").exists()


@pytest.mark.parametrize("content", [b"hi\n", b"\x89MCAP0\r\n" + bytes(range(256)) * 20])
def test_replay_of_a_garbage_file_fails_clearly_without_opening_the_console(labconsole, tmp_path, content):
    (tmp_path / "garbage.mcap").write_bytes(content)
    r = labconsole("replay", "garbage.mcap", timeout=60)
    no_traceback(r)
    assert r.rc == 1 and r.err.startswith("labconsole replay: garbage.mcap"), r.err
    assert "\x1b[" not in r.out  # no console was drawn


def test_validate_dev_zero_ends_with_a_clear_error_not_memory_error(labconsole):
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    r = labconsole("validate", "/dev/zero", timeout=60)
    no_traceback(r)
    assert r.rc == 2 and "larger than 16 MiB" in r.err


def test_validate_numbers_lines_from_one_and_says_what_to_do(labconsole, tmp_path):
    (tmp_path / "p.jsonl").write_text('{"action": "grasp", "args": {"object": "probe"}}\n'
                                      '{"action": "dispense", "args": {"station": "station_acid", "target": "beaker", "mass_g": 5000}}\nnot json\n')
    r = labconsole("validate", "p.jsonl")
    no_traceback(r)
    assert r.rc == 1
    lines = r.out.splitlines()
    assert lines[0].startswith("line   1: ok") and any(l.startswith("line   3: BLOCKED") for l in lines)
    assert "would be blocked (lines 2, 3)" in lines[-1] or "would be blocked (line 3)" in lines[-1], r.out
    j = labconsole("validate", "p.jsonl", "--json")
    import json

    assert [json.loads(l)["index"] for l in j.out.splitlines()] == [0, 1, 2]  # machine-readable, unchanged
