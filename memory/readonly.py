"""The bank's SQL surface for people: one read-only statement on a locked-down connection.

Every read path (``labconsole sql``, the console's Memory screen, ``ExperienceBank.sql``) runs
here, never on the writer's connection:

- exactly one statement, and only a query (``SELECT``/``WITH``/``FROM``/``VALUES``/``TABLE``,
  ``DESCRIBE``/``SHOW``/``SUMMARIZE``, ``EXPLAIN``): ``SELECT 1; DELETE FROM experiences`` and
  ``WITH x AS (SELECT 1) DELETE ...`` are refused before DuckDB runs anything;
- on a separate connection opened ``read_only`` through the guarded path (memory/guard.py) with external access disabled
  (``enable_external_access = false``: no files read or written, no ``COPY``/``EXPORT``, no
  ``read_csv``/``glob``, no ``ATTACH``, no ``INSTALL``/``LOAD``; extension autoload and
  autoinstall off) and then the configuration locked (``SET lock_configuration = true``: no ``SET``
  undoes it);
- a live bank (the writer holds its file) is queried through a snapshot the writer takes first
  (``ExperienceBank.snapshot``), because DuckDB refuses a second, differently configured
  connection to a file in the same process; a bank another process holds is copied.

Writes go only through the bank's API (``maintain``, ``feedback``, ``rollback``...).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Sequence

import duckdb

from . import guard
from .records import BankError

#: Statement types a read may be (DESCRIBE, SHOW and SUMMARIZE parse as SELECT).
QUERY_TYPES = frozenset({duckdb.StatementType.SELECT, duckdb.StatementType.EXPLAIN})
#: Longest query text accepted, characters.
MAX_QUERY_CHARS = 100_000


def check_query(query: str) -> None:
    """Refuse anything but exactly one query statement (BankError says why)."""
    if not isinstance(query, str) or not query.strip():
        raise BankError("empty query: give one SELECT statement")
    if len(query) > MAX_QUERY_CHARS:
        raise BankError(f"the query is {len(query)} characters, more than {MAX_QUERY_CHARS}")
    try:
        statements = duckdb.extract_statements(query)
    except duckdb.Error as exc:
        raise BankError(f"query failed: {exc}") from exc
    if len(statements) != 1:
        raise BankError(f"{len(statements)} statements given; the SQL surface runs exactly one query (no ';' between statements)")
    kind = statements[0].type
    if kind not in QUERY_TYPES:
        name = str(kind).rsplit(".", 1)[-1]
        raise BankError(f"{name} is not a query: the SQL surface is read-only (SELECT, WITH, DESCRIBE, SHOW, SUMMARIZE, EXPLAIN); "
                        "change the bank with `labconsole memory` or the bank's API")


def connect_read_only(path: str | os.PathLike[str]) -> duckdb.DuckDBPyConnection:
    """A read-only connection to a bank (or sweep) file through the guarded path (memory/guard.py):
    external access off, settings locked, the catalogue verified, this code's views in front."""
    spath = str(path)
    if not Path(spath).exists():
        raise BankError(f"no experience bank at {spath}: check the --memory path, or run a trial with that path to create one")
    try:
        con = guard.connect(spath, read_only=True)
    except duckdb.IOException as exc:
        if "lock" in str(exc).lower():
            raise BankError(f"{spath} is locked by another process that has it open for writing (DuckDB allows one writer). DuckDB said: {exc}") from exc
        raise BankError(f"cannot open experience bank {spath}: {exc}") from exc
    except duckdb.Error as exc:
        raise BankError(f"cannot open experience bank {spath}: {exc}") from exc
    try:
        if guard.verify_catalogue(con, spath, writable=False, allow_sweep=True) == "bank":
            guard.shadow_views(con)
    except BaseException:
        con.close()
        raise
    return con


def query_file(path: str | os.PathLike[str], query: str, params: Sequence[Any] | None = None) -> tuple[list[str], list[tuple]]:
    """Run one read-only query on a bank file: (column names, rows)."""
    check_query(query)
    con = connect_read_only(path)
    try:
        try:
            cur = con.execute(query, list(params or []))
        except duckdb.Error as exc:
            raise BankError(f"query failed: {exc}") from exc
        if cur.description is None:
            return [], []
        return [d[0] for d in cur.description], cur.fetchall()
    finally:
        con.close()


def query_live(bank: Any, query: str, params: Sequence[Any] | None = None) -> tuple[list[str], list[tuple]]:
    """Run one read-only query on a bank this process holds open (``bank.snapshot`` first)."""
    check_query(query)
    if getattr(bank, "read_only", False):
        # A read-only bank cannot write a snapshot; its file is not being written by us: copy it.
        with private_copy(bank.path) as copy:
            return query_file(copy, query, params)
    with tempfile.TemporaryDirectory(prefix="labbank-read-") as tmp:
        snap = bank.snapshot(Path(tmp) / "snapshot.duckdb")
        return query_file(snap, query, params)


@contextmanager
def private_copy(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A copy of a bank file (and its write-ahead log) in a temporary folder, removed after."""
    src = Path(path)
    with tempfile.TemporaryDirectory(prefix="labbank-copy-") as tmp:
        copy = Path(tmp) / src.name
        shutil.copy2(src, copy)
        wal = Path(str(src) + ".wal")
        if wal.exists():
            shutil.copy2(wal, str(copy) + ".wal")
        yield copy
