"""The executor on Ray against in-process: speed-up, overhead, start-up, fleet transfer, bank writer.

Parts (``--parts``, default all):

- ``speedup``: the same 4-stream ``bench evolve`` sweep (LabEvolver and Inner-only x 2 seeds,
  chemistry bench) run local serial, then on Ray started here (one worker per core), in one
  run; wall time, the streams' CPU time, whether the rows are identical (wall times and random
  trial ids aside), and Ray's start-up time.
- ``overhead``: ``--noop-units`` units that do nothing, local and on Ray: wall time per unit, and
  the cost of one ``run`` call (its row actor).
- ``fleet``: a new lab (``lab-1``) joining a fleet whose 3 other labs (lab-2..4) have run
  ``--fleet-trials`` trials each, against the same lab learning alone for ``--alone-trials``:
  mean additions and lab time over its first ``--join-trials`` trials, beside the alone lab's
  first trials and its trials 21-30. The bank writer's calls and service rate come with it.
- ``writer``: a client calling the fleet's writer actor in a loop (``retrieve``, round trips).

The machine may be shared: every figure says what it measured; CPU time helps to read them.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

NAME = "cluster"
HELP = "Ray vs local: 4-stream speed-up, overhead per unit, start-up, fleet transfer to a new lab, bank writer calls/s"
PARTS = ("speedup", "overhead", "fleet", "writer")
TARGET = {"speedup": ">= 1.7x (4 streams, 2 cores)", "overhead_ms_per_unit": "<= 50",
          "fleet": "the fleet lab's first 5 trials reach the alone lab's trials 21-30 level"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated parts (default {','.join(PARTS)})")
    parser.add_argument("--trials", type=int, default=5, help="speedup: trials per stream (default 5)")
    parser.add_argument("--cluster", default="ray", help="ray (default: $RAY_ADDRESS, else an instance started here) or a cluster's address")
    parser.add_argument("--noop-units", type=int, default=40, help="overhead: no-op units (default 40)")
    parser.add_argument("--fleet-trials", type=int, default=17, help="fleet: trials of each of the 3 fleet labs (default 17: 51 in all)")
    parser.add_argument("--join-trials", type=int, default=5, help="fleet: the new lab's trials in the fleet (default 5)")
    parser.add_argument("--alone-trials", type=int, default=30, help="fleet: trials of the same lab alone (default 30)")
    parser.add_argument("--writer-calls", type=int, default=300, help="writer: retrieve calls from one client (default 300)")


def _noop(i: int) -> dict[str, Any]:
    return {"i": i}


def _stable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "trial_id")} for r in rows]


def speedup(args: argparse.Namespace, ex: Any, tmp: Path) -> dict[str, Any]:
    from labconsole.cluster import open_executor
    from labconsole.experiments.streams import StreamUnit
    from labconsole.experiments.continual import EvolveConfig

    def units() -> list[StreamUnit]:
        return [StreamUnit(f"{m}-s{s}", EvolveConfig.for_task("ph", trials=args.trials, seed=s, method=m, lab="chemistry"))
                for m in ("labevolver", "inner") for s in (1, 2)]

    out: dict[str, Any] = {"streams": 4, "trials_per_stream": args.trials, "lab": "chemistry bench (no MuJoCo)"}
    t0, c0 = time.perf_counter(), time.process_time()
    with open_executor("local", workdir=tmp / "local") as local:
        lr = local.run(units())
    out["local_serial"] = {"wall_s": round(time.perf_counter() - t0, 2), "cpu_s": round(time.process_time() - c0, 2)}
    t0 = time.perf_counter()
    rr = ex.run(units(), progress=False)
    out["ray"] = {"wall_s": round(time.perf_counter() - t0, 2), "cpu_s_streams": round(sum(r.cpu_s for r in rr), 2),
                  "workers": ex.describe().get("cpus")}
    out["speedup"] = round(out["local_serial"]["wall_s"] / out["ray"]["wall_s"], 2)
    # What the machine gave each run (CPU seconds per wall second), and the speed-up two free
    # cores would give if the streams' CPU time is what takes the time (4 streams, 2 workers).
    out["cores_used"] = {"local_serial": round(out["local_serial"]["cpu_s"] / out["local_serial"]["wall_s"], 2),
                         "ray": round(out["ray"]["cpu_s_streams"] / out["ray"]["wall_s"], 2)}
    workers = float(out["ray"]["workers"] or 1)
    out["cpu_bound_speedup_estimate"] = round(out["local_serial"]["cpu_s"] / (out["ray"]["cpu_s_streams"] / min(workers, 4)), 2)
    out["rows_identical"] = all(a.ok and b.ok and _stable(a.rows) == _stable(b.rows) for a, b in zip(lr, rr))
    out["wall_s_per_stream"] = round(out["local_serial"]["wall_s"] / 4, 2)
    out["cpu_s_per_trial"] = round(out["local_serial"]["cpu_s"] / (4 * args.trials), 3)
    out["checkpoint"] = checkpoint_cost(tmp / "local" / "labevolver-s1")
    return out


def checkpoint_cost(workdir: Path) -> dict[str, Any]:
    """What a stream's commit costs after a trial: copying its bank (file and log), best of 5."""
    import shutil

    from labconsole.experiments.streams import final_bank

    bank = final_bank(workdir)
    if bank is None:
        return {}
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        shutil.copyfile(bank, workdir / "probe.duckdb")
        times.append(time.perf_counter() - t0)
    (workdir / "probe.duckdb").unlink()
    return {"bank_mb": round(bank.stat().st_size / 1e6, 2), "copy_ms": round(1000 * min(times), 2)}


def overhead(args: argparse.Namespace, ex: Any) -> dict[str, Any]:
    from labconsole.cluster import TrialUnit, open_executor

    n = args.noop_units
    units = [TrialUnit(f"noop-{i}", _noop, (i,), i) for i in range(n)]
    with open_executor("local") as local:
        t0 = time.perf_counter()
        local.run(units)
        local_s = time.perf_counter() - t0
    ex.run(units[:2])  # warm: workers started, the function exported
    t0 = time.perf_counter()
    ex.run(units)
    ray_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ex.run(units[:1])
    one_s = time.perf_counter() - t0
    cpus = float(ex.describe().get("cpus") or 1)
    return {"units": n, "local_ms_per_unit": round(1000 * local_s / n, 3), "ray_ms_per_unit_wall": round(1000 * ray_s / n, 1),
            "ray_ms_per_unit_worker": round(1000 * ray_s * cpus / n, 1), "ray_one_unit_run_ms": round(1000 * one_s, 1),
            "note": "wall per unit = sweep wall / units (with every worker busy); worker = wall x workers / units: what one "
                    "unit costs a worker beyond its own work; one-unit run: a whole run() call of one no-op unit"}


def fleet(args: argparse.Namespace, cluster: str, tmp: Path) -> dict[str, Any]:
    from labconsole.experiments.sweep import run_streams
    from labconsole.experiments.continual import EvolveConfig
    from labconsole.experiments.fleet import FleetConfig, means, run_fleet

    bank = str(tmp / "fleet.duckdb")
    t0 = time.perf_counter()
    fleet_run = run_fleet(FleetConfig(labs=3, trials=args.fleet_trials, first_lab=2), cluster=cluster, memory=bank, workdir=str(tmp / "fleet"))
    fleet_s = time.perf_counter() - t0
    # The new lab joins the fleet's bank (lab time is the lab's: the join runs here).
    joined = run_fleet(FleetConfig(labs=1, trials=args.join_trials, first_lab=1), cluster="local", memory=bank, workdir=str(tmp / "join"))
    alone = run_streams({"alone": EvolveConfig.for_task("ph", trials=args.alone_trials, lab="chemistry", lab_id="lab-1", profile_seed=1)},
                        cluster=cluster, workdir=tmp / "alone", progress=False)
    rows_alone = [r.to_dict() for r in alone.runs["alone"].rows]
    rows_join = joined.rows["lab-1"]
    k = args.join_trials
    fl, a_first, a_late = means(rows_join[:k]), means(rows_alone[:k]), means(rows_alone[20:30])
    reached = {key: fl[key] is not None and a_late[key] is not None and fl[key] <= a_late[key] for key in ("additions", "lab_time_s")}
    return {"fleet_trials": 3 * args.fleet_trials, "fleet_wall_s": round(fleet_s, 1),
            "fleet_lab_first": fl, "alone_first": a_first, "alone_trials_21_30": a_late, "target_met": reached,
            "fleet_labs_last": {lab: means(rows[-5:]) for lab, rows in fleet_run.rows.items()},
            "bank_after_fleet": fleet_run.bank, "bank_after_join": joined.bank,
            "writer_during_fleet": fleet_run.writer, "failed": {**fleet_run.failed, **joined.failed, **alone.failed}}


def writer(args: argparse.Namespace, tmp: Path) -> dict[str, Any]:
    import ray

    from labconsole.cluster.shared_bank import BankWriter

    src = tmp / "fleet.duckdb"
    path = str(tmp / "writer.duckdb")
    if src.exists():
        import shutil

        shutil.copyfile(src, path)  # a bank with the fleet's records in it
    w = ray.remote(BankWriter).options(num_cpus=0).remote(path)
    features = {"task": "ph", "lab_id": "lab-1", "initial_ph": 7.2, "target_ph": 5.0}
    call = ("retrieve", ("ph", "bring the beaker to pH 5.0", features), {"k": 5, "log": False})
    ray.get(w.batch.remote([call]))
    ray.get(w.reset_stats.remote())
    t0 = time.perf_counter()
    for _ in range(args.writer_calls):
        ray.get(w.batch.remote([call]))
    client_s = time.perf_counter() - t0
    stats = ray.get(w.writer_stats.remote())
    ray.get(w.close.remote())
    ray.kill(w)
    size = None
    import duckdb

    with duckdb.connect(path, read_only=True) as con:
        size = con.execute("SELECT count(*) FROM experiences").fetchone()[0]
    return {"bank_records": size, "calls": args.writer_calls, "client_calls_per_s": round(args.writer_calls / client_s, 1),
            "client_ms_per_call": round(1000 * client_s / args.writer_calls, 2), "writer_service": stats["by_method"].get("retrieve")}


def run(args: argparse.Namespace) -> dict[str, Any]:
    from labconsole.cluster import open_executor

    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise SystemExit(f"bench cluster: unknown part(s) {bad}; use {', '.join(PARTS)}")
    out: dict[str, Any] = {"benchmark": NAME, "command": "labconsole " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else None,
                           "target": TARGET, "note": "measured on whatever machine ran it; on a shared machine wall times vary"}
    with tempfile.TemporaryDirectory(prefix="labconsole-bench-cluster-") as tmp:
        t0 = time.perf_counter()
        with open_executor(args.cluster, workdir=Path(tmp) / "ray") as ex:
            out["startup"] = {**ex.describe(), "connect_s": round(time.perf_counter() - t0, 2)}
            if "speedup" in parts:
                print("bench cluster: speedup (local serial, then Ray)", file=sys.stderr)
                out["speedup"] = speedup(args, ex, Path(tmp))
            if "overhead" in parts:
                print("bench cluster: overhead", file=sys.stderr)
                out["overhead"] = overhead(args, ex)
            if "fleet" in parts:
                print("bench cluster: fleet join", file=sys.stderr)
                out["fleet"] = fleet(args, args.cluster, Path(tmp))
            if "writer" in parts:
                print("bench cluster: bank writer", file=sys.stderr)
                out["writer"] = writer(args, Path(tmp))
    return out
