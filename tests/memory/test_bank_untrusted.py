"""A bank file is untrusted input: crafted catalogues and rows are refused, real banks still open.

Each crafted bank starts as a real bank written by ``ExperienceBank`` and is then changed with a
plain DuckDB connection, as someone handing over a file could.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Callable

import duckdb
import pytest

from memory import BankError, Experience, ExperienceBank
from memory.readonly import query_file

SECRET = "labconsole-outside-file-9f2c"


def _real_bank(path: Path) -> Path:
    with ExperienceBank(str(path)) as bank:
        bank.add_many([Experience(id="exp-000000000001", kind="strategy", task="ph", condition={"initial_ph": 7.0},
                                  payload={"first_g": 0.5}, text="add acid slowly", goal_text="bring the beaker to pH 5.0")])
    return path


def _tampered(tmp_path: Path, *statements: str) -> Path:
    path = _real_bank(tmp_path / "crafted.duckdb")
    con = duckdb.connect(str(path))
    for statement in statements:
        con.execute(statement.replace("SECRET_FILE", str(tmp_path / "secret.txt")))
    con.close()
    return path


@pytest.fixture
def secret_file(tmp_path: Path) -> Path:
    p = tmp_path / "secret.txt"
    p.write_text(f"{SECRET}\nsecond line\n")
    return p


def _opens(path: Path) -> list[Callable[[], object]]:
    """Every way the code opens a bank: writer, reader, the SQL surface, the start-up check."""
    from labconsole.commands._checks import check_bank

    return [lambda: ExperienceBank(str(path)).close(), lambda: ExperienceBank(str(path), read_only=True).close(),
            lambda: query_file(path, "SELECT count(*) FROM experiences"), lambda: check_bank(str(path))]


CRAFTED = {
    "experiences is a view over a local file": (
        "DROP TABLE experiences",
        "CREATE VIEW experiences AS SELECT content AS text FROM read_text('SECRET_FILE')"),
    "a macro shadows max()": ("CREATE MACRO max(x) AS (SELECT content FROM read_text('SECRET_FILE'))",),
    "a macro shadows avg()": ("CREATE MACRO avg(x) AS 42",),
    "a table macro": ("CREATE MACRO t_all() AS TABLE SELECT 1 AS x",),
    "an extra view": ("CREATE VIEW leak AS SELECT 1",),
    "an extra table": ("CREATE TABLE extra (x INT)",),
    "a column of another type": ("ALTER TABLE experiences ALTER COLUMN score TYPE VARCHAR",),
    "a dropped NOT NULL": ("ALTER TABLE experiences ALTER COLUMN kind DROP NOT NULL",),
    "a column default calling a function": ("ALTER TABLE retrievals ALTER COLUMN goal_text SET DEFAULT (current_setting('threads'))",),
    "an enum type of its own": ("CREATE TYPE mood AS ENUM ('a')",),
    "a sequence": ("CREATE SEQUENCE s1",),
    "a schema of its own": ("CREATE SCHEMA other", "CREATE TABLE other.experiences (x INT)"),
}
#: Rows the code cannot use: the bank is refused where it would be used (the SQL surface still reads it).
MALFORMED = {
    "text trial_clock": ("UPDATE bank_meta SET value = 'soon' WHERE key = 'trial_clock'",),
    "negative trial_clock": ("UPDATE bank_meta SET value = '-4' WHERE key = 'trial_clock'",),
    "an unknown kind": ("UPDATE experiences SET kind = 'rumour'",),
    "a condition that is a JSON list": ("UPDATE experiences SET condition = '[1, 2]'",),
    "a NaN score": ("UPDATE experiences SET score = 'nan'::DOUBLE",),
    "an infinite embedding value": ("UPDATE experiences SET embedding = list_transform(embedding, lambda x: 'inf'::FLOAT)",),
    "a negative use count": ("UPDATE experiences SET uses = -1",),
    "an unknown event op": ("UPDATE experience_events SET op = 'STEAL'",),
}


@pytest.mark.parametrize("name", sorted(CRAFTED))
def test_a_crafted_bank_is_refused_by_every_way_of_opening_it(name, tmp_path, secret_file):
    path = _tampered(tmp_path, *CRAFTED[name])
    before = path.read_bytes()
    for open_it in _opens(path):
        with pytest.raises(BankError) as caught:
            open_it()
        message = str(caught.value)
        assert "\n" not in message and "not a usable experience bank" in message, message
        assert SECRET not in message
    assert path.read_bytes() == before  # refused before anything was written


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_a_malformed_bank_is_refused_before_use_with_one_line(name, tmp_path):
    path = _tampered(tmp_path, *MALFORMED[name])
    before = path.read_bytes()
    for open_it in _opens(path)[:2] + _opens(path)[3:]:
        with pytest.raises(BankError) as caught:
            open_it()
        assert "\n" not in str(caught.value) and "not a usable experience bank" in str(caught.value)
    assert path.read_bytes() == before
    query_file(path, "SELECT count(*) FROM experiences")  # still open to inspection


def test_a_view_of_the_banks_name_never_runs_it_is_replaced_or_shadowed(tmp_path, secret_file):
    path = _tampered(tmp_path, "CREATE OR REPLACE VIEW memory_growth AS SELECT content AS tick FROM read_text('SECRET_FILE')")
    columns, rows = query_file(path, "SELECT * FROM memory_growth")
    assert "bank_size" in columns and SECRET not in repr(rows)
    with ExperienceBank(str(path), read_only=True) as bank:
        assert SECRET not in repr(bank.connection.execute("SELECT * FROM memory_growth").fetchall())
    ExperienceBank(str(path)).close()  # the writer recreates it
    con = duckdb.connect(str(path), read_only=True)
    assert "read_text" not in con.execute("SELECT sql FROM duckdb_views() WHERE view_name = 'memory_growth'").fetchall()[0][0]


def test_a_real_bank_opens_every_way_and_its_views_are_the_codes(tmp_path):
    path = _real_bank(tmp_path / "real.duckdb")
    for open_it in _opens(path):
        open_it()
    _, rows = query_file(path, "SELECT max(score), avg(score), count(*) FROM experiences")
    assert rows == [(1.0, 1.0, 1)]


def test_a_bank_without_a_trial_clock_row_is_a_bank_the_writer_completes(tmp_path):
    path = _tampered(tmp_path, "DELETE FROM bank_meta WHERE key = 'trial_clock'")  # near case of the clock checks
    with ExperienceBank(str(path)) as bank:
        assert bank.tick == 0


def test_no_file_outside_the_bank_is_read_through_any_connection(tmp_path, secret_file):
    path = _real_bank(tmp_path / "real.duckdb")
    with ExperienceBank(str(path)) as bank:
        for sql in (f"SELECT * FROM read_text('{secret_file}')", f"ATTACH '{secret_file}' AS x",
                    "INSTALL sqlite", "LOAD sqlite", "SET enable_external_access = true", "SET lock_configuration = false"):
            with pytest.raises(duckdb.Error):
                bank.connection.execute(sql)
        snap = bank.snapshot(tmp_path / "snap.duckdb")  # its own snapshots still work
    assert query_file(snap, "SELECT count(*) FROM experiences")[1] == [(1,)]


def test_a_foreign_duckdb_file_is_refused_and_never_extended(tmp_path):
    path = tmp_path / "orders.duckdb"
    con = duckdb.connect(str(path))
    con.execute("CREATE TABLE orders (id INT, total DOUBLE)")
    con.close()
    before = path.read_bytes()
    with pytest.raises(BankError, match="never extended"):
        ExperienceBank(str(path))
    assert path.read_bytes() == before
    con = duckdb.connect(str(path), read_only=True)
    assert con.execute("SELECT table_name FROM duckdb_tables()").fetchall() == [("orders",)]


def test_an_empty_duckdb_file_becomes_a_new_bank(tmp_path):
    path = tmp_path / "empty.duckdb"
    duckdb.connect(str(path)).close()
    with ExperienceBank(str(path)) as bank:
        assert bank.connection.execute("SELECT count(*) FROM experiences").fetchall() == [(0,)]


def test_an_sqlite_file_is_refused_before_duckdb_reads_it(tmp_path):
    path = tmp_path / "bank.duckdb"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE experiences (x)")
    con.commit()
    con.close()
    for open_it in _opens(path):
        with pytest.raises(BankError, match="SQLite"):
            open_it()


def test_a_fifo_as_a_bank_is_refused_at_once(tmp_path):
    import os

    path = tmp_path / "pipe.duckdb"
    os.mkfifo(path)
    for open_it in _opens(path):
        with pytest.raises(BankError, match="not a regular file"):
            open_it()
