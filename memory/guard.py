"""A bank file is untrusted input: the one guarded way to open it, and what is checked before use.

A ``.duckdb`` file a person is handed can hold more than tables: a VIEW named ``experiences`` over
``read_text('/etc/...')``, a MACRO named ``max`` or ``avg`` that shadows the built-in and forges
every result, a column DEFAULT that calls either. And a file that is not DuckDB at all (SQLite,
say) makes DuckDB fetch an extension over the network to read it. So every connection to a bank
file is opened here (:func:`connect`):

- the file must be a regular DuckDB file (magic bytes checked before DuckDB sees it);
- extensions are never installed or loaded (``autoinstall_known_extensions``,
  ``autoload_known_extensions``, ``allow_community_extensions`` off);
- no file but the bank itself is read or written (``enable_external_access = false``; a writer
  may use one private folder of its own for snapshots, ``allowed_directories``), Python objects
  are never scanned by name (``python_enable_replacements = false``), and then the configuration
  is locked (``lock_configuration = true``: no ``SET`` undoes any of it);

and then its catalogue is compared with the one ``schema.sql`` and ``views.sql`` build
(:func:`verify_catalogue`): the expected tables as base tables with the expected columns, types,
nullability, defaults and constraints; no macros, types, sequences or schemas of the file's own;
no views but the bank's, which a writer recreates and a reader shadows with its own temporary
copies. A non-empty DuckDB file that is not a bank is refused, never extended. Finally
:func:`verify_rows` checks the values the code relies on (whole-number clock, known kinds and
operations, JSON objects, finite scores and embeddings), so a malformed bank is refused with one
line before a trial starts, not at its end.
"""

from __future__ import annotations

import functools
import os
import stat
from pathlib import Path
from typing import Any

import duckdb

from .records import KINDS, OPS, BankError
from .schema import VIEWS, sql_file

#: DuckDB writes "DUCK" at byte 8 of every database file.
DUCKDB_MAGIC = b"DUCK"
#: Settings given when the database starts (some cannot be changed later).
START_CONFIG: dict[str, Any] = {
    "autoinstall_known_extensions": False,
    "autoload_known_extensions": False,
    "allow_community_extensions": False,
    "allow_unsigned_extensions": False,
}
#: A sweep file (``labconsole evolve --sweep-db``) is read with ``sql``, not used as a bank.
SWEEP_KEY = "sweep_streams"
SWEEP_VIEWS = frozenset({"curve_by_method"})


def refuse(path: str, what: str) -> BankError:
    """The one-line error for a bank that cannot be used, with what to do."""
    return BankError(f"{path} is not a usable experience bank: {what}. Nothing was used or written; "
                     "give --memory a bank made by labconsole, or a new path to start one")


def check_file(path: str) -> None:
    """Refuse a path that is not a regular file holding a DuckDB database (a missing file is fine)."""
    if path == ":memory:":
        return
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise BankError(f"cannot open experience bank {path}: {exc.strerror}") from exc
    if stat.S_ISDIR(st.st_mode):
        raise BankError(f"{path} is a folder; give --memory a .duckdb file")
    if not stat.S_ISREG(st.st_mode):
        raise BankError(f"{path} is not a regular file (a pipe, device or socket); give --memory a .duckdb file")
    if st.st_size == 0:
        return  # DuckDB makes an empty file a new database
    with open(path, "rb") as f:
        head = f.read(12)
    if head[8:12] != DUCKDB_MAGIC:
        what = "an SQLite database" if head.startswith(b"SQLite form") else "not a DuckDB database file"
        raise BankError(f"{path} is not an experience bank ({what}). "
                        "Give --memory the path of a bank (.duckdb), or a new path to create one there")


def connect(path: str | os.PathLike[str], *, read_only: bool, private_dir: str | None = None) -> duckdb.DuckDBPyConnection:
    """The guarded connection to a bank file (see the module docstring).

    ``private_dir``: one folder (it need not exist yet) the connection may still ATTACH files in,
    for a writer's snapshots. DuckDB's lock and damage errors propagate as ``duckdb.Error``.
    """
    spath = str(path)
    check_file(spath)
    con = duckdb.connect(spath, read_only=read_only, config=dict(START_CONFIG))
    try:
        if private_dir:
            con.execute("SET allowed_directories = [?]", [str(Path(private_dir)) + os.sep])
        con.execute("SET enable_external_access = false")
        con.execute("SET python_enable_replacements = false")
        # DuckDB's progress bar writes to stdout, which belongs to the CLI's results.
        con.execute("SET enable_progress_bar = false")
        con.execute("SET lock_configuration = true")
    except BaseException:
        con.close()
        raise
    return con


@functools.lru_cache(maxsize=1)
def reference_catalogue() -> dict[str, Any]:
    """The catalogue ``schema.sql`` and ``views.sql`` build, in the shape :func:`catalogue` reads."""
    con = duckdb.connect(":memory:", config=dict(START_CONFIG))
    try:
        con.execute(sql_file("schema.sql"))
        con.execute(sql_file("views.sql"))
        return catalogue(con)
    finally:
        con.close()


def _rows(con: duckdb.DuckDBPyConnection, query: str) -> list[tuple]:
    return con.execute(query).fetchall()


def catalogue(con: duckdb.DuckDBPyConnection) -> dict[str, Any]:
    """The user objects of the connection's own database: tables (with columns), views, the rest."""
    db = "database_name = current_database() AND NOT internal"
    tables: dict[str, list[tuple]] = {name: [] for (name,) in _rows(con, f"SELECT table_name FROM duckdb_tables() WHERE {db}")}
    for table, *column in _rows(con, f"SELECT table_name, column_name, data_type, is_nullable, column_default FROM duckdb_columns() "
                                     f"WHERE {db} ORDER BY table_name, column_index"):
        if table in tables:
            tables[table].append(tuple(column))
    constraints = sorted(_rows(con, "SELECT table_name, constraint_type, constraint_text FROM duckdb_constraints() "
                                    "WHERE database_name = current_database()"))
    return {
        "tables": tables,
        "constraints": [c for c in constraints if c[0] in tables],
        "views": sorted(name for (name,) in _rows(con, f"SELECT view_name FROM duckdb_views() WHERE {db} AND NOT temporary")),
        "macros": sorted(f"{name} ({kind})" for name, kind in _rows(con, f"SELECT DISTINCT function_name, function_type FROM duckdb_functions() WHERE {db}")),
        "types": sorted(name for (name,) in _rows(con, f"SELECT type_name FROM duckdb_types() WHERE {db}")),
        "sequences": sorted(name for (name,) in _rows(con, "SELECT sequence_name FROM duckdb_sequences() WHERE database_name = current_database() AND NOT temporary")),
        "schemas": sorted(name for (name,) in _rows(con, f"SELECT schema_name FROM duckdb_schemas() WHERE {db} AND schema_name <> 'main'")),
    }


def _is_sweep(con: duckdb.DuckDBPyConnection, tables: dict[str, list[tuple]]) -> bool:
    if [c[:2] for c in tables.get("bank_meta", [])] != [("key", "VARCHAR"), ("value", "VARCHAR")]:
        return False
    return bool(_rows(con, f"SELECT 1 FROM bank_meta WHERE key = '{SWEEP_KEY}'"))


def verify_catalogue(con: duckdb.DuckDBPyConnection, path: str, *, writable: bool, allow_sweep: bool = False) -> str:
    """Compare the file's catalogue with the bank's; returns "new", "bank" or "sweep", else raises.

    "new": nothing in the file yet (a writer creates the schema). A reader refuses an empty file.
    """
    found = catalogue(con)
    own = [f"{kind[:-1]} {', '.join(found[kind])}" for kind in ("macros", "types", "sequences", "schemas") if found[kind]]
    if own:
        raise refuse(path, "it defines its own " + "; ".join(own) + " (a bank holds only its tables and views)")
    if not found["tables"] and not found["views"]:
        if writable:
            return "new"
        raise refuse(path, "it holds no tables (an empty DuckDB file)")
    if allow_sweep and _is_sweep(con, found["tables"]):
        extra = sorted(set(found["views"]) - SWEEP_VIEWS)
        if extra:
            raise refuse(path, f"a sweep file with views of its own ({', '.join(extra)})")
        return "sweep"
    ref = reference_catalogue()
    if "bank_meta" not in found["tables"]:
        raise refuse(path, "a DuckDB file of something else (no bank_meta table); it is never extended into a bank")
    for name in found["views"]:
        if name in ref["tables"]:
            raise refuse(path, f"{name} is a view, not the bank's table")
        if name not in VIEWS:
            raise refuse(path, f"view {name} is not one of the bank's ({', '.join(VIEWS)})")
    for name, columns in found["tables"].items():
        if name not in ref["tables"]:
            raise refuse(path, f"table {name} is not one of the bank's ({', '.join(sorted(ref['tables']))})")
        if columns != ref["tables"][name]:
            want = ", ".join(f"{c[0]} {c[1]}" for c in ref["tables"][name])
            raise refuse(path, f"table {name} has columns other than the bank's ({want}), or other types, nullability or defaults")
    missing = sorted(set(ref["tables"]) - set(found["tables"]))
    if missing and not writable:
        raise refuse(path, f"tables missing: {', '.join(missing)}")
    ref_constraints = [c for c in ref["constraints"] if c[0] in found["tables"]]
    if found["constraints"] != ref_constraints:
        raise refuse(path, "its tables' constraints (keys, NOT NULL, CHECK) differ from the bank's")
    return "bank"


def shadow_views(con: duckdb.DuckDBPyConnection) -> None:
    """Give a read-only connection this code's views as temporary views (they shadow the file's)."""
    sql = sql_file("views.sql").replace("CREATE OR REPLACE VIEW", "CREATE OR REPLACE TEMP VIEW")
    con.execute(sql)


def _json_ok(column: str, shape: str | None = None) -> str:
    ok = f"({column} IS NULL OR json_valid({column}::VARCHAR))"
    if shape:
        ok = f"({column} IS NULL OR (json_valid({column}::VARCHAR) AND json_type({column}::VARCHAR) = '{shape}'))"
    return ok


def _quoted(values: tuple[str, ...]) -> str:
    return ", ".join(f"'{v}'" for v in values)


#: (table, what is wrong, SQL condition of a bad row). Reads each table once; ms for thousands of rows.
ROW_CHECKS: tuple[tuple[str, str, str], ...] = (
    ("bank_meta", "bank_meta.schema_version or trial_clock is not a whole number >= 0",
     "key IN ('schema_version', 'trial_clock') AND coalesce(TRY_CAST(value AS BIGINT) < 0, true)"),
    ("experiences", f"an experience of a kind other than {', '.join(KINDS)}", f"kind NOT IN ({_quoted(KINDS)})"),
    ("experiences", "an experience whose condition or payload is not a JSON object",
     f"NOT ({_json_ok('condition', 'OBJECT')} AND {_json_ok('payload', 'OBJECT')})"),
    ("experiences", "an experience with a score or embedding that is not finite",
     "NOT isfinite(score) OR NOT isfinite(list_sum(embedding))"),
    ("experiences", "an experience with a negative count or tick",
     "least(reinforcements, merges, uses, successes, failures, created_tick, last_useful_tick) < 0"),
    ("experience_events", f"an event whose op is not one of {', '.join(OPS)}, or whose delta is not finite",
     f"op NOT IN ({_quoted(OPS)}) OR NOT isfinite(delta)"),
    ("experience_events", "an event whose before/after is not JSON", f"NOT ({_json_ok('before')} AND {_json_ok('after')})"),
    ("trials", "a trial whose goal or metrics is not JSON", f"NOT ({_json_ok('goal')} AND {_json_ok('metrics')})"),
    ("steps", "a step whose action, verdict or result is not JSON",
     f"NOT ({_json_ok('action')} AND {_json_ok('verdict')} AND {_json_ok('result')})"),
    ("retrievals", "a retrieval whose features are not JSON", f"NOT {_json_ok('features')}"),
)


def verify_rows(con: duckdb.DuckDBPyConnection, path: str) -> None:
    """Refuse a bank whose values the code cannot use (BankError naming the first problem found)."""
    for table, what, bad in ROW_CHECKS:
        # A damaged block raises duckdb.Error here, which the CLI explains as damage.
        count = _rows(con, f"SELECT count(*) FROM {table} WHERE {bad}")[0][0]
        if count:
            raise refuse(path, f"{count} row(s) of {table}: {what}")
