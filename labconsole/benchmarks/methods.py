"""The four methods on each task over seeds: success, additions, gate intercepts, lab time.

Every trial runs headless on one lab (``lab-1``, one hidden profile) through the same safety
gate, with the planner policy by default. LabEvolver keeps one fresh experience bank per task,
filled by the seeds in order (seed 1's trial teaches seed 2's), as the outer loop intends; the
other methods use no experience. Success is judged on the agent's final measurement (as in
every trial); the simulator's truth is reported beside it.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from agents.goals import DEFAULT_LIQUID, Goal
from labconsole.arguments import parse_seeds

NAME = "methods"
HELP = "act / react / inner / labevolver on each task over seeds: success rate, additions, gate intercepts, lab time"

METHOD_ORDER = ("act", "react", "inner", "labevolver")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", default="ph,phec", help="comma-separated tasks: ph, phec, pour (default ph,phec)")
    parser.add_argument("--methods", default=",".join(METHOD_ORDER), help="comma-separated methods (default all four)")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1-5"), help="seeds, e.g. 1-5 or 1,3,7 (default 1-5)")
    parser.add_argument("--target-ph", type=float, default=None, help="target pH (default 5.0 for ph, 6.0 for phec)")
    parser.add_argument("--target-ec", type=float, default=300.0, help="target EC for phec, uS/cm (default 300)")
    parser.add_argument("--liquid", default=DEFAULT_LIQUID, help=f"liquid for pour (default {DEFAULT_LIQUID})")
    parser.add_argument("--mass", type=float, default=20.0, help="target mass for pour, g (default 20)")
    parser.add_argument("--max-steps", type=int, default=120, help="Operator steps per trial (default 120)")
    parser.add_argument("--profile-seed", type=int, default=0, help="hidden lab profile seed (default 0)")
    parser.add_argument("--trials", action="store_true", help="also list every trial")
    from labconsole.cluster import add_cluster_argument

    add_cluster_argument(parser)


def goal_for(task: str, args: argparse.Namespace) -> Goal:
    """The task's goal from the benchmark's flags (``labconsole.session.goal_for``, the one goal builder)."""
    from labconsole.session import goal_for as build

    return build(task, target=args.target_ph, target_ec=args.target_ec, liquid=args.liquid, mass=args.mass)


def run_trials(tasks: list[str], methods: list[str], seeds: list[int], args: argparse.Namespace, progress: Any = None) -> list[dict[str, Any]]:
    """Every (task, method, seed) trial; one dict per trial."""
    from labconsole.experiments.rows import trial_row
    from labconsole.session import RunSpec, Session, run_trial

    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench_methods_") as tmp:
        for task in tasks:
            goal = goal_for(task, args)
            for method in methods:
                memory = str(Path(tmp) / f"{task}-{method}.duckdb") if method == "labevolver" else None
                first = RunSpec(goal=goal, method=method, lab_id="lab-1", profile_seed=args.profile_seed, memory=memory, camera_events=False, max_steps=args.max_steps)
                session = Session.open(first)
                try:
                    for seed in seeds:
                        t0 = time.perf_counter()
                        r = run_trial(session, replace(first, seed=seed))
                        truth = session.lab.truth()["vessels"].get("beaker", {})
                        row = {
                            **trial_row(r), "wall_time_s": round(time.perf_counter() - t0, 2),
                            "truth": {k: round(v, 3) for k, v in truth.items() if k in ("ph", "ec_us_cm", "liquid_g") and isinstance(v, float)},
                        }
                        rows.append(row)
                        if progress is not None:
                            progress(row)
                finally:
                    session.close()
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per task and method: success rate and means over the seeds."""
    table = []
    keys = sorted({(r["task"], r["method"]) for r in rows}, key=lambda k: (k[0], METHOD_ORDER.index(k[1]) if k[1] in METHOD_ORDER else 99))
    for task, method in keys:
        group = [r for r in rows if r["task"] == task and r["method"] == method]
        table.append({
            "task": task,
            "method": method,
            "trials": len(group),
            "success": round(sum(r["success"] for r in group) / len(group), 3),
            "additions": round(statistics.fmean(r["additions"] for r in group), 2),
            "gate_intercepts": round(statistics.fmean(r["gate_intercepts"] for r in group), 2),
            "lab_time_s": round(statistics.fmean(r["lab_time_s"] for r in group), 1),
        })
    return table


def markdown(table: list[dict[str, Any]]) -> str:
    head = "| task | method | success | additions | gate intercepts | lab time (s) |\n|---|---|---|---|---|---|"
    lines = [f"| {r['task']} | {r['method']} | {r['success'] * r['trials']:.0f}/{r['trials']} | {r['additions']:.1f} | {r['gate_intercepts']:.1f} | {r['lab_time_s']:.0f} |" for r in table]
    return "\n".join([head, *lines])


def run(args: argparse.Namespace) -> dict[str, Any]:
    import sys

    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        if m not in METHOD_ORDER:
            raise SystemExit(f"labconsole bench methods: unknown method {m!r}; use {', '.join(METHOD_ORDER)}")
    for task in tasks:
        try:
            goal_for(task, args)
        except ValueError as exc:
            raise SystemExit(f"labconsole bench methods: {exc}") from None

    def progress(row: dict[str, Any]) -> None:
        print(f"[bench methods] {row['task']:<5} {row['method']:<10} seed {row['seed']}: {'ok ' if row['success'] else 'MISS'} "
              f"{row['additions']} additions, {row['gate_intercepts']} intercepts, {row['lab_time_s']:.0f} s lab ({row['wall_time_s']:.1f} s wall) {row['report'][:80]}", file=sys.stderr)

    t0 = time.perf_counter()
    cluster = None
    if args.cluster != "local":
        rows, cluster = run_on_cluster(tasks, methods, args.seeds, args, progress)
    else:
        rows = run_trials(tasks, methods, args.seeds, args, progress)
    table = summarise(rows)
    out: dict[str, Any] = {"seeds": args.seeds, "policy": "planner", "table": table, "markdown": markdown(table), "wall_time_s": round(time.perf_counter() - t0, 1)}
    if cluster is not None:
        out.update(cluster)
    if args.trials:
        out["trials"] = rows
    return out


def _one_trial(task: str, method: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    return run_trials([task], [method], [seed], args)[0]


def _labevolver_seeds(workdir: Any, task: str, seeds: list[int], args: argparse.Namespace) -> Any:
    # Its bank carries from seed to seed: one stream. A retry runs it again from a fresh bank,
    # which gives the same rows (each trial is seeded), so nothing is repeated or lost.
    yield from enumerate(run_trials([task], ["labevolver"], seeds, args))


def run_on_cluster(tasks: list[str], methods: list[str], seeds: list[int], args: argparse.Namespace, progress: Any) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The same trials through the executor: one unit per trial, one stream per LabEvolver task."""
    from labconsole.cluster import ClusterError, FnStreamUnit, TrialUnit, open_executor

    plain = argparse.Namespace(**{k: v for k, v in vars(args).items() if k != "func"})
    units: list[Any] = []
    for task in tasks:
        for method in methods:
            if method == "labevolver":
                units.append(FnStreamUnit(f"{task}-labevolver", _labevolver_seeds, len(seeds), (task, seeds, plain)))
            else:
                units += [TrialUnit(f"{task}-{method}-s{seed}", _one_trial, (task, method, seed, plain)) for seed in seeds]
    try:
        ex = open_executor(args.cluster, workdir=args.cluster_dir)
    except ClusterError as exc:
        raise SystemExit(f"bench methods: {exc}") from None
    with ex:
        info = ex.describe()
        results = ex.run(units, on_row=lambda e: progress(e.row))
    rows = [row for r in results for row in r.rows]
    failed = {r.key: r.error for r in results if not r.ok}
    return rows, {"cluster": info, **({"failed": failed} if failed else {})}
