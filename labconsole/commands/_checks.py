"""Checks a command makes before it starts a trial: the bank opens and reads whole, the default
bank of bare ``labconsole``, the goal's values. Each failure is an error a person can act on."""

from __future__ import annotations

import os
from pathlib import Path

from labconsole.data_folder import default_bank_path, default_recordings_folder  # noqa: F401  (the commands' names for them)

MEMORY_ENV = "LABCONSOLE_MEMORY"


class GoalError(ValueError):
    """A goal value out of range or out of the bench's reach (exit 2, before any trial)."""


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
    if not path or path == ":memory:":
        return
    folder = Path(path).parent
    if not Path(path).exists() and not folder.is_dir() and Path(path) != default_bank_path():
        # A mistyped folder must not quietly grow a new tree and a new, empty bank there.
        raise FileNotFoundError(2, f"no such folder {folder}: create it first (mkdir -p {folder}), or give --memory a path in an existing folder", path)
    if not Path(path).exists():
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


def check_recording_target(record: str | None) -> None:
    """Fail now, not after the lab started, when ``--record`` cannot be written.

    ``record`` is a ``.mcap`` file or a folder for one file per trial; a missing folder is
    created (as the trial would), and the folder must take a new file. Raises OSError saying
    which folder and why: a file in the way, no permission, a read-only file system.
    """
    if not record:
        return
    import tempfile

    target = Path(record).expanduser()
    folder = target.parent if target.suffix == ".mcap" else target
    existing = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise NotADirectoryError(20, f"cannot record into {folder}: {existing} is a file, not a folder", str(record))
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".labconsole-write-check-"):
            pass
    except OSError as exc:
        raise PermissionError(exc.errno or 13, f"cannot record into {folder}: {exc.strerror or exc} (in {existing or folder}); "
                                               "record to a folder you can write (--record DIR)", str(record)) from None
