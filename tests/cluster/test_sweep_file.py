"""``labconsole evolve --seeds`` through the executor, and its sweep file read by ``labconsole sql``."""

from __future__ import annotations

import json

from labconsole.cli import main


def test_evolve_over_seeds_writes_one_sweep_file_that_labconsole_sql_reads(tmp_path, capsys):
    sweep, bank = tmp_path / "sweep.duckdb", tmp_path / "lab1.duckdb"
    rc = main(["evolve", "--lab", "chemistry", "--trials", "2", "--seeds", "1-2", "--memory", str(bank),
               "--sweep-db", str(sweep), "--quiet", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and [r["config"]["seed"] for r in out["runs"]] == [1, 2]
    assert [s["status"] for s in out["streams"]] == ["ok", "ok"]
    # Each seed's bank is kept beside the --memory name.
    assert (tmp_path / "lab1.seed1.duckdb").exists() and (tmp_path / "lab1.seed2.duckdb").exists()
    rc = main(["sql", "SELECT seed, count(*) AS trials FROM curve GROUP BY seed ORDER BY seed", "--memory", str(sweep), "--json"])
    assert rc == 0 and json.loads(capsys.readouterr().out) == [{"seed": 1, "trials": 2}, {"seed": 2, "trials": 2}]
    rc = main(["sql", "SELECT DISTINCT stream FROM trials ORDER BY stream", "--memory", str(sweep), "--json"])
    assert rc == 0 and [r["stream"] for r in json.loads(capsys.readouterr().out)] == ["labevolver-s1", "labevolver-s2"]


def test_evolve_refuses_an_existing_sweep_file(tmp_path, capsys):
    sweep = tmp_path / "sweep.duckdb"
    sweep.write_bytes(b"")
    rc = main(["evolve", "--lab", "chemistry", "--trials", "1", "--seeds", "1-2", "--sweep-db", str(sweep), "--quiet"])
    assert rc == 2 and "exists" in capsys.readouterr().err
