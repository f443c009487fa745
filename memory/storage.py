"""How the bank's records become DuckDB rows and back: connection, JSON, row shapes."""

from __future__ import annotations

import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping

import duckdb

from . import guard
from .records import BankError, Experience

#: Columns of `experiences` that map one-to-one onto `Experience` fields (order of SELECTs).
EXP_COLUMNS = (
    "id kind task condition payload text goal_text trial_id step_first step_last score "
    "reinforcements merges uses successes failures created_tick last_useful_tick"
).split()


def now() -> datetime:
    """Current UTC time for TIMESTAMP columns."""
    # DuckDB TIMESTAMP is zone-less; store UTC.
    return datetime.now(timezone.utc).replace(tzinfo=None)


def dumps(value: Any) -> str:
    """JSON text for a JSON column; sorted keys so equal dicts give equal text."""
    return json.dumps(value, sort_keys=True, default=str)


def loads(value: Any) -> Any:
    """Decode a JSON column (DuckDB returns JSON as text); NULL stays None."""
    return json.loads(value) if isinstance(value, str) else value


def open_connection(path: str | os.PathLike[str], read_only: bool, private_dir: str | None = None) -> duckdb.DuckDBPyConnection:
    """Connect to a bank file through the guarded path (memory/guard.py), turning DuckDB's lock
    and missing-file errors into advice. ``private_dir``: the writer's snapshot folder."""
    spath = str(path)
    if read_only and spath != ":memory:" and not Path(spath).exists():
        raise BankError(
            f"no experience bank at {spath}: check the --memory path, or run a trial with that "
            "path to create one"
        )
    try:
        con = guard.connect(spath, read_only=read_only, private_dir=private_dir)
    except duckdb.IOException as exc:
        if "lock" in str(exc).lower():
            raise BankError(
                f"{spath} is locked by another process that has it open for writing "
                f"(DuckDB allows one writer). Query it through that process, open a snapshot "
                f"(ExperienceBank.snapshot), or copy the file together with its .wal ({spath}.wal holds "
                f"commits not yet in the file). DuckDB said: {exc}"
            ) from exc
        raise BankError(f"cannot open experience bank {spath}: {exc}") from exc
    except duckdb.Error as exc:  # a checksum-damaged or truncated file
        raise BankError(f"cannot open experience bank {spath}: {exc}") from exc
    return con


def row_to_experience(row: tuple) -> Experience:
    """An `Experience` from a row selected as `EXP_COLUMNS`."""
    data = dict(zip(EXP_COLUMNS, row))
    data["condition"] = loads(data["condition"])
    data["payload"] = loads(data["payload"])
    return Experience(**data)


def sql_str(value: str) -> str:
    """Quote a string for a SQL literal (ATTACH takes no parameters)."""
    return value.replace("'", "''")


def action_type(action: Mapping[str, Any]) -> str | None:
    """The action's name for `steps.action_type` (the LabSkill dict names it one of several ways)."""
    for key in ("type", "kind", "name", "skill", "action"):
        value = action.get(key)
        if isinstance(value, str):
            return value
    return None


def blocked(verdict: Mapping[str, Any]) -> bool:
    """Whether a gate verdict blocked the action (read leniently: the gate's dict is not ours)."""
    if verdict.get("blocked") is True:
        return True
    for key in ("ok", "allowed", "passed"):
        if verdict.get(key) is False:
            return True
    for key in ("verdict", "status", "decision"):
        value = verdict.get(key)
        if isinstance(value, str) and value.lower() in ("block", "blocked", "deny", "denied"):
            return True
    return False


def verdict_field(verdict: Mapping[str, Any], name: str) -> str | None:
    """`layer` or `code` of a blocking verdict, from the verdict or its nested exception."""
    if verdict.get(name) is not None:
        return str(verdict[name])
    for nest in ("exception", "block", "error"):
        inner = verdict.get(nest)
        if isinstance(inner, Mapping) and inner.get(name) is not None:
            return str(inner[name])
    return None
