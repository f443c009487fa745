"""Create and migrate the bank's schema (DDL lives in schema.sql and views.sql)."""

from __future__ import annotations

from importlib import resources

import duckdb

from .embedding import EMBEDDING_DIM
from .records import BankError

SCHEMA_VERSION = 1
VIEWS = ("experience_usefulness", "memory_growth", "gate_intercepts", "retrieval_hit_rates", "experience_provenance", "model_costs")

#: version -> statements that bring a bank from version-1 to version. Empty so far; add an entry
#: (never edit schema.sql in place for a shipped version) when the schema changes.
MIGRATIONS: dict[int, list[str]] = {}

assert EMBEDDING_DIM == 256, "schema.sql declares embedding FLOAT[256]; keep them in step"


def first_row(cursor: duckdb.DuckDBPyConnection) -> tuple | None:
    """First row of a result, fetching all of it.

    DuckDB 2 refuses new work on a connection whose last result was only partly fetched, so
    never leave a `fetchone()` dangling.
    """
    rows = cursor.fetchall()
    return rows[0] if rows else None


def sql_file(name: str) -> str:
    """Text of one of the package's SQL files."""
    return resources.files(__package__).joinpath(name).read_text(encoding="utf-8")


def schema_version(con: duckdb.DuckDBPyConnection) -> int | None:
    """The bank's schema version, or None for an empty database."""
    try:
        row = first_row(con.execute("SELECT value FROM bank_meta WHERE key = 'schema_version'"))
    except duckdb.CatalogException:
        return None
    return int(row[0]) if row else None


def ensure_schema(con: duckdb.DuckDBPyConnection) -> int:
    """Create tables and views if missing, run pending migrations, return the version."""
    version = schema_version(con)
    if version is not None and version > SCHEMA_VERSION:
        raise BankError(
            f"this bank has schema version {version}, newer than this code's {SCHEMA_VERSION}; "
            "upgrade labconsole or open a copy made by the matching version"
        )
    con.execute("BEGIN")
    try:
        con.execute(sql_file("schema.sql"))
        for v in range((version or SCHEMA_VERSION) + 1, SCHEMA_VERSION + 1):
            for statement in MIGRATIONS.get(v, []):
                con.execute(statement)
        con.execute(sql_file("views.sql"))
        con.execute(
            "INSERT OR REPLACE INTO bank_meta VALUES ('schema_version', ?)", [str(SCHEMA_VERSION)]
        )
        con.execute("INSERT OR IGNORE INTO bank_meta VALUES ('trial_clock', '0')")
        con.execute("COMMIT")
    except Exception:
        con.execute("ROLLBACK")
        raise
    return SCHEMA_VERSION
