"""``labconsole sql`` and ``labconsole memory``, driven through their argparse plug-ins."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from labconsole.commands import memory as memory_command
from labconsole.commands import sql as sql_command
from memory import ExperienceBank

from memory_testkit import ph_skill


@pytest.fixture
def cli():
    parser = argparse.ArgumentParser(prog="labconsole")
    sub = parser.add_subparsers()
    sql_command.register(sub)
    memory_command.register(sub)

    def run(*argv: str) -> int:
        args = parser.parse_args(list(argv))
        return args.func(args)

    return run


@pytest.fixture
def bank_file(tmp_path: Path) -> tuple[str, str]:
    path = tmp_path / "bank.duckdb"
    exp = ph_skill(trial_id="t1", step_first=0, step_last=3)
    with ExperienceBank(path) as bank:
        bank.record_trial("t1", "ph", "labevolver", "scripted", 1, "lab-1", {"target_ph": 5.0}, recording="t1.mcap")
        bank.maintain([exp], [], True, "t1")
        bank.maintain([ph_skill(g_per_ph=4.4)], [], True, "t2")
    return str(path), exp.id


def test_sql_prints_a_table_by_default(cli, bank_file, capsys) -> None:
    path, exp_id = bank_file
    assert cli("sql", "SELECT id, kind FROM experiences", "--memory", path) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["id", "kind"]
    assert lines[2].split() == [exp_id, "skill"]
    assert lines[-1] == "(1 row)"


def test_sql_json_is_a_list_of_objects(cli, bank_file, capsys) -> None:
    path, exp_id = bank_file
    assert cli("sql", "SELECT id, merges, created_at FROM experiences", "--memory", path, "--json") == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["id"] == exp_id and row["merges"] == 2 and isinstance(row["created_at"], str)


def test_sql_csv_has_a_header_line(cli, bank_file, capsys) -> None:
    path, _ = bank_file
    assert cli("sql", "SELECT tick, adds, updates FROM memory_growth", "--memory", path, "--csv") == 0
    assert capsys.readouterr().out == "tick,adds,updates\n1,1,0\n2,0,1\n"


def test_sql_bad_query_shows_duckdbs_message_and_the_tables(cli, bank_file, capsys) -> None:
    path, _ = bank_file
    assert cli("sql", "SELECT * FROM experiencez", "--memory", path) == 1
    err = capsys.readouterr().err
    assert "experiencez" in err and "tables: trials" in err


def test_sql_opens_read_only(cli, bank_file, capsys) -> None:
    path, _ = bank_file
    assert cli("sql", "DELETE FROM experiences", "--memory", path) == 1
    assert "read-only" in capsys.readouterr().err.lower()


def test_missing_bank_file_says_what_to_check(cli, tmp_path, capsys) -> None:
    assert cli("sql", "SELECT 1", "--memory", str(tmp_path / "nope.duckdb")) == 1
    assert "check the --memory path" in capsys.readouterr().err


def test_memory_stats_json(cli, bank_file, capsys) -> None:
    path, _ = bank_file
    assert cli("memory", "stats", "--memory", path, "--json") == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["experiences"] == 1 and stats["trial_clock"] == 2 and stats["events_by_op"] == {"ADD": 1, "UPDATE": 1}


def test_memory_show_names_the_recording_stretch(cli, bank_file, capsys) -> None:
    path, exp_id = bank_file
    assert cli("memory", "show", exp_id, "--memory", path) == 0
    assert "trial t1, steps 0..3" in capsys.readouterr().out
    assert cli("memory", "show", exp_id, "--memory", path, "--json") == 0
    assert json.loads(capsys.readouterr().out)["recording"] == "t1.mcap"


def test_memory_history_then_rollback(cli, bank_file, capsys) -> None:
    path, exp_id = bank_file
    assert cli("memory", "history", exp_id, "--memory", path, "--json") == 0
    events = json.loads(capsys.readouterr().out)
    assert [e["op"] for e in events] == ["ADD", "UPDATE"]
    assert cli("memory", "rollback", str(events[1]["event_id"]), "--memory", path, "--json") == 0
    assert json.loads(capsys.readouterr().out)["op"] == "ROLLBACK"
    with ExperienceBank(path, read_only=True) as bank:
        assert bank.get(exp_id).payload == {"g_per_ph": 4.0}


def test_memory_show_unknown_id_is_one_line_error(cli, bank_file, capsys) -> None:
    path, _ = bank_file
    assert cli("memory", "show", "exp-nope", "--memory", path) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: no live experience 'exp-nope'") and "Traceback" not in err
