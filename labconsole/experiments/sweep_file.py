"""A sweep's results in one DuckDB file: every stream's curve and bank, each row keyed by stream.

Tables: ``streams`` (one row per unit: status, error, attempts, tags, config), ``curve`` (every
committed row, typed columns, with ``stream`` and the unit's tags such as method and seed), and
the per-stream banks' ``trials``, ``steps``, ``experiences`` (without the embedding),
``experience_events`` and ``retrievals`` with a ``stream`` column in front; ``bank_meta``
(the banks' schema version, and ``sweep_streams``). View
``curve_by_method``: per method and trial, means over the streams (seeds).

    labconsole sql "SELECT method, avg(additions) FROM curve WHERE trial > 80 GROUP BY method" --memory sweep.duckdb
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Sequence

BANK_TABLES = ("trials", "steps", "experiences", "experience_events", "retrievals")


def gather(path: str | Path, units: Sequence[Any], results: Sequence[Any]) -> Path:
    """Write the sweep file ``path`` (refused if it exists) from the units and their results."""
    import duckdb
    import pyarrow as pa

    from labconsole.experiments.streams import final_bank

    target = Path(path)
    if target.exists():
        raise FileExistsError(f"{target} exists; the sweep file is written once: choose a new name or remove it")
    target.parent.mkdir(parents=True, exist_ok=True)
    by_key = {r.key: r for r in results}
    temps: list[Path] = []
    con = duckdb.connect(str(target))
    try:
        streams = []
        for u in units:
            r = by_key[u.key]
            config = getattr(u, "config", None)
            streams.append({"stream": u.key, "status": r.status, "error": r.error, "attempts": r.attempts, "rows": len(r.rows),
                            "wall_s": r.wall_s, "tags": json.dumps(getattr(u, "tags", {}) or {}),
                            "config": json.dumps(config.to_dict() if hasattr(config, "to_dict") else None, default=str)})
        _create(con, "streams", pa.Table.from_pylist(streams), ("tags", "config"))
        curve = [{"stream": u.key, **{k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in row.items()}}
                 for u in units for row in by_key[u.key].rows]
        if curve:
            _create(con, "curve", pa.Table.from_pylist(curve), ())
            cols = set(curve[0])
            group = "method" if "method" in cols else "stream"
            means = ", ".join(f"avg({c}::DOUBLE) AS {c}" for c in ("success", "additions", "gate_intercepts", "lab_time_s", "memory_size") if c in cols)
            con.execute(f"CREATE VIEW curve_by_method AS SELECT {group}, trial, count(*) AS streams, {means} FROM curve GROUP BY ALL ORDER BY ALL")
        made: set[str] = set()
        version = None
        for u in units:
            bank = final_bank(Path(by_key[u.key].workdir)) if by_key[u.key].workdir else None
            if bank is None or not bank.exists():
                continue
            if Path(str(bank) + ".wal").exists():
                # A stream that did not finish: attach a private copy that may replay its log.
                tmp = target.with_name(f".{target.name}.{u.key}.duckdb")
                shutil.copyfile(bank, tmp)
                shutil.copyfile(str(bank) + ".wal", str(tmp) + ".wal")
                temps.append(tmp)
                con.execute(f"ATTACH '{_sql_str(str(tmp))}' AS s")
            else:
                con.execute(f"ATTACH '{_sql_str(str(bank))}' AS s (READ_ONLY)")
            try:
                if version is None:
                    version = con.execute("SELECT value FROM s.bank_meta WHERE key = 'schema_version'").fetchone()[0]
                for table in BANK_TABLES:
                    select = "* EXCLUDE (embedding)" if table == "experiences" else "*"
                    body = f"SELECT '{_sql_str(u.key)}' AS stream, {select} FROM s.{table}"
                    con.execute(f"INSERT INTO {table} {body}" if table in made else f"CREATE TABLE {table} AS {body}")
                    made.add(table)
            finally:
                con.execute("DETACH s")
        # ``labconsole sql`` opens banks: say which schema the gathered tables follow, and that
        # this file is a sweep (each bank table has a stream column in front).
        con.execute("CREATE TABLE bank_meta (key VARCHAR PRIMARY KEY, value VARCHAR NOT NULL)")
        con.execute("INSERT INTO bank_meta VALUES ('schema_version', ?), ('sweep_streams', ?)", [str(version or 0), str(len(units))])
        con.execute("CHECKPOINT")
    finally:
        con.close()
        for tmp in temps:
            for p in (tmp, Path(str(tmp) + ".wal")):
                p.unlink(missing_ok=True)
    return target


def _create(con: Any, name: str, table: Any, json_columns: Sequence[str]) -> None:
    con.register("_batch", table)
    try:
        replace = f" REPLACE ({', '.join(f'{c}::JSON AS {c}' for c in json_columns)})" if json_columns else ""
        con.execute(f"CREATE TABLE {name} AS SELECT *{replace} FROM _batch")
    finally:
        con.unregister("_batch")


def _sql_str(s: str) -> str:
    return s.replace("'", "''")
