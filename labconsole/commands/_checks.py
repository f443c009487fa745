"""Checks a command makes before it starts a trial: the bank opens and reads whole, the default
bank of bare ``labconsole``, the goal's values. Each failure is an error a person can act on."""

from __future__ import annotations

import os
from pathlib import Path

MEMORY_ENV = "LABCONSOLE_MEMORY"


class GoalError(ValueError):
    """A goal value out of range or out of the bench's reach (exit 2, before any trial)."""


def default_bank_path() -> Path:
    """Where bare ``labconsole`` keeps its experience bank: ``$XDG_DATA_HOME/labconsole/bank.duckdb``,
    else ``~/.local/share/labconsole/bank.duckdb`` (the XDG base-directory default)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "labconsole" / "bank.duckdb"


def default_bank_argv() -> list[str]:
    """Arguments bare ``labconsole`` adds to ``run``: the default bank, unless $LABCONSOLE_MEMORY names one.

    The main job learns across runs: each console trial's experience is kept for the next.
    """
    if os.environ.get(MEMORY_ENV):
        return []
    return ["--memory", str(default_bank_path())]


def check_goal(goal: object) -> None:
    """Raise :class:`GoalError` naming every bad value of ``goal`` with its valid range."""
    from agents.goals import goal_problems

    problems = goal_problems(goal)  # type: ignore[arg-type]
    if problems:
        raise GoalError("; ".join(problems))


def check_bank(path: str | None) -> None:
    """Fail now, not at the end of a trial, on a bank that will not open, is not a bank, or is malformed.

    The bank is opened the one guarded way (memory/guard.py: no external access, no extensions,
    its catalogue compared with the bank's, its values checked), so a file that is not DuckDB, a
    foreign DuckDB file, a bank another process holds, a bank with views or macros of its own or
    malformed rows each raise a one-line error here, before the lab starts and before anything is
    written. Reading every table once touches every block, so a damaged block is found (ms for a
    bank of thousands of records). A missing file is fine: the trial creates it.
    """
    if not path or path == ":memory:" or not Path(path).exists():
        return
    if Path(path).is_dir():
        raise IsADirectoryError(21, "is a folder; give --memory a .duckdb file", path)
    from memory import guard

    con = guard.connect(path, read_only=True)  # a writer's lock raises here, naming its PID
    try:
        if guard.verify_catalogue(con, path, writable=True) == "new":
            return
        guard.verify_rows(con, path)
        tables = con.execute("SELECT table_name FROM duckdb_tables() WHERE database_name = current_database()").fetchall()
        for (table,) in tables:
            cur = con.execute(f'SELECT * FROM "{table}"')
            while cur.fetchmany(4096):
                pass
    finally:
        con.close()
