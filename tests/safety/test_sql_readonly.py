"""Issue 14, findings 1 and 6: every SQL read path is one query on a read-only, locked-down
connection (memory/readonly.py); nothing a query says can write the bank, touch a file or load
an extension."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from labconsole.commands import sql as sql_command
from memory import BankError, Experience, ExperienceBank
from memory.readonly import check_query


def _records() -> list[Experience]:
    return [
        Experience(id=f"exp-00000000000{c}", kind="skill", task="ph", condition={"reagent": "HCl"}, payload={"k": 0.9}, text=f"record {c}", goal_text="pH 5")
        for c in "abc"
    ]


@pytest.fixture
def live_bank(tmp_path: Path):
    bank = ExperienceBank(tmp_path / "bank.duckdb")
    bank.add_many(_records())
    bank.record_trial("t1", "ph", "labevolver", "scripted", 1, "lab-1", {"target_ph": 5.0})
    yield bank
    bank.close()


def _counts(bank: ExperienceBank) -> tuple[int, int, int]:
    con = bank.connection
    return tuple(con.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in ("experiences", "experience_events", "trials"))  # type: ignore[return-value]


WRITES = [
    "SELECT 1; DELETE FROM experiences",
    "WITH x AS (SELECT 1) DELETE FROM experience_events",
    "FROM trials; DROP VIEW memory_growth",
    "DELETE FROM experiences",
    "UPDATE experiences SET score = 99",
    "DROP TABLE trials",
    "CREATE TEMP TABLE t AS SELECT 1",
    "SET enable_external_access = true",
    "INSTALL httpfs",
    "LOAD httpfs",
    "CHECKPOINT",
    "ATTACH ':memory:' AS other",
]


@pytest.mark.parametrize("query", WRITES)
def test_a_write_on_the_live_bank_is_refused_and_changes_nothing(live_bank: ExperienceBank, query: str) -> None:
    before = _counts(live_bank)
    with pytest.raises(BankError):
        live_bank.sql(query)
    assert _counts(live_bank) == before
    assert live_bank.sql("SELECT count(*) FROM memory_growth")[1][0][0] >= 0  # the view is still there


def test_external_access_is_off_for_a_query(live_bank: ExperienceBank, tmp_path: Path) -> None:
    target = tmp_path / "out.csv"
    for query in (
        f"COPY experiences TO '{target}'",
        f"EXPORT DATABASE '{tmp_path / 'dump'}'",
        "SELECT * FROM read_csv('/etc/passwd', sep = ':')",
        "SELECT * FROM glob('*')",
        "SELECT * FROM read_text('/etc/hostname')",
        f"ATTACH '{tmp_path / 'other.duckdb'}' AS other",
    ):
        with pytest.raises(BankError):
            live_bank.sql(query)
    assert not target.exists() and not (tmp_path / "dump").exists() and not (tmp_path / "other.duckdb").exists()


def test_a_select_on_the_live_bank_sees_its_latest_rows(live_bank: ExperienceBank) -> None:
    # The allowed near case: queries, views, DESCRIBE, parameters; and rows just written.
    live_bank.record_step("t1", 1, {"action": "observe", "args": {}}, {"allowed": True}, {"ok": True}, t_lab=0.5)
    assert live_bank.sql("SELECT count(*) FROM experiences WHERE kind = ?", ["skill"])[1] == [(3,)]
    assert live_bank.sql("WITH s AS (SELECT * FROM steps) SELECT count(*) FROM s;")[1] == [(1,)]
    assert live_bank.sql("DESCRIBE experiences")[1][0][0] == "id"
    assert live_bank.sql("SELECT tick FROM memory_growth")[0] == ["tick"]


def test_check_query_names_what_was_wrong() -> None:
    with pytest.raises(BankError, match="2 statements"):
        check_query("SELECT 1; SELECT 2")
    with pytest.raises(BankError, match="DELETE is not a query"):
        check_query("WITH x AS (SELECT 1) DELETE FROM experiences")
    with pytest.raises(BankError, match="empty"):
        check_query("  ")
    check_query("SELECT 1;")  # one statement with its semicolon is fine


@pytest.fixture
def cli():
    parser = argparse.ArgumentParser(prog="labconsole")
    sql_command.register(parser.add_subparsers())

    def run(*argv: str) -> int:
        args = parser.parse_args(list(argv))
        return args.func(args)

    return run


def test_cli_sql_refuses_copy_to_a_file_and_several_statements(cli, live_bank: ExperienceBank, tmp_path: Path, capsys) -> None:
    path = str(live_bank.path)
    live_bank.close()
    target = tmp_path / "pwned.csv"
    assert cli("sql", f"COPY experiences TO '{target}'", "--memory", path) == 1
    assert not target.exists()
    assert cli("sql", "SELECT 1 AS a; SELECT 2 AS b", "--memory", path) == 1
    err = capsys.readouterr().err
    assert "2 statements" in err
    assert cli("sql", "SELECT * FROM read_csv('/etc/passwd')", "--memory", path) == 1
    assert "disabled" in capsys.readouterr().err
    assert cli("sql", "SELECT count(*) AS n FROM experiences", "--memory", path, "--csv") == 0
    assert capsys.readouterr().out == "n\n3\n"


def _writer(path: Path) -> subprocess.Popen:
    code = textwrap.dedent(f"""
        import time
        from memory import Experience, ExperienceBank
        bank = ExperienceBank({str(path)!r})
        bank.add_many([Experience(id=f"exp-00000000000{{c}}", kind="skill", task="ph", condition={{}}, payload={{}}, text="r", goal_text="g") for c in "abc"])
        bank.flush()
        print("ready", flush=True)
        time.sleep(60)
    """)
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def test_cli_delete_on_a_locked_bank_never_prints_success(cli, tmp_path: Path, capsys) -> None:
    path = tmp_path / "bank.duckdb"
    proc = _writer(path)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    try:
        assert cli("sql", "DELETE FROM experiences", "--memory", str(path)) == 1
        out, err = capsys.readouterr()
        assert "Count" not in out and out == ""
        assert "not a query" in err
        assert cli("sql", "SELECT count(*) AS n FROM experiences", "--memory", str(path), "--csv") == 0
        assert capsys.readouterr().out == "n\n3\n"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
