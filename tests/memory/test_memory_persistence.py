"""Crash safety and copies: committed changes survive kill -9; snapshots and locked files."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from memory import BankError, ExperienceBank

from memory_testkit import ph_skill

_WRITER = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {tests!r})
    from memory import ExperienceBank
    from memory_testkit import ph_skill
    bank = ExperienceBank({path!r})
    for n in range(1000):
        bank.maintain([ph_skill(initial_ph=3.0 + n * 0.7 % 7, g_per_ph=1.0 + n)], [], True, f"t{{n}}")
        print(n, flush=True)   # after the commit: trial n is durable
        {pause}
    """
)


def _start_writer(path: Path, pause: str = "") -> subprocess.Popen:
    code = _WRITER.format(tests=str(Path(__file__).parent), path=str(path), pause=pause)
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).parents[2])


def test_bank_reopened_after_sigkill_holds_every_committed_trial(tmp_path: Path) -> None:
    path = tmp_path / "bank.duckdb"
    proc = _start_writer(path)
    assert proc.stdout is not None
    committed = -1
    while committed < 5:
        committed = int(proc.stdout.readline())
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with ExperienceBank(path) as bank:
        # Every printed trial is in; at most one more (committed before the kill reached it).
        assert committed + 1 <= bank.tick <= committed + 2
        events = bank.sql("SELECT count(DISTINCT tick) FROM experience_events")[1][0][0]
        assert events == bank.tick
        assert bank.stats()["experiences"] >= 1


def test_snapshot_is_a_standalone_copy(tmp_path: Path) -> None:
    bank = ExperienceBank(tmp_path / "live.duckdb")
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    bank.snapshot(tmp_path / "snap.duckdb")
    bank.maintain([], [exp.id], True, "t2")  # after the snapshot: not in it
    with ExperienceBank(tmp_path / "snap.duckdb", read_only=True) as snap:
        assert snap.get(exp.id).score == 1.0
        assert snap.sql("SELECT count(*) FROM memory_growth")[1] == [(1,)]
    bank.close()


def test_snapshot_refuses_to_overwrite(tmp_path: Path) -> None:
    (tmp_path / "snap.duckdb").write_text("x")
    with ExperienceBank(tmp_path / "live.duckdb") as bank, pytest.raises(BankError, match="choose a new file"):
        bank.snapshot(tmp_path / "snap.duckdb")


def test_locked_bank_is_explained(tmp_path: Path) -> None:
    path = tmp_path / "bank.duckdb"
    proc = _start_writer(path, pause="time.sleep(60)")
    assert proc.stdout is not None
    proc.stdout.readline()
    try:
        with pytest.raises(BankError, match="one writer"):
            ExperienceBank(path, read_only=True)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()


def test_sql_command_on_a_locked_bank_queries_a_copy(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from labconsole.commands import sql

    path = tmp_path / "bank.duckdb"
    proc = _start_writer(path, pause="time.sleep(60)")
    assert proc.stdout is not None
    proc.stdout.readline()
    try:
        parser = argparse.ArgumentParser()
        sql.register(parser.add_subparsers())
        args = parser.parse_args(["sql", "SELECT count(*) AS n FROM experiences", "--memory", str(path), "--csv"])
        assert args.func(args) == 0
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    out, err = capsys.readouterr()
    assert out == "n\n1\n"
    assert "open for writing by another process" in err and "copy" in err
