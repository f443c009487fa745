"""LabEvolver against Inner-only (and ReAct) on the same lab, goals, samples and seeds.

Each method runs the same ``--trials`` pH trials in a fresh copy of the same hidden lab (the
trial plan is a function of ``--seed`` and the trial number only); LabEvolver keeps its own
experience bank across them. The figures are the means over the last ``--window`` trials (the
paper's protocol: additions 5.67 -> 2.33, completion time -48 % against ReAct), beside the first
window's, so the learning shows.

``--lab mujoco`` (default) is the MuJoCo bench, ~10-30 s of wall time per trial on a laptop
core; ``--lab chemistry`` is the chemistry-only bench (no robot physics, ~1-2 s a trial), and
its figures say so.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

NAME = "evolve"
HELP = "LabEvolver vs Inner-only (and ReAct) over N pH trials of one lab: additions and lab time of the last 20"

PAPER = {"additions": {"react_or_inner": 5.67, "labevolver": 2.33}, "lab_time_change_vs_react": -0.48}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int, default=100, help="trials per method (default 100)")
    parser.add_argument("--seed", type=int, default=1, help="run seed: goals, samples and trial seeds (default 1)")
    parser.add_argument("--seeds", default=None, metavar="1-4", help="several run seeds (one stream per method and seed; figures are means over the seeds); runs through the executor")
    parser.add_argument("--lab", choices=["mujoco", "chemistry"], default="mujoco", help="mujoco (default) or chemistry (no robot physics, fast)")
    parser.add_argument("--methods", default="labevolver,inner", help="comma-separated methods (default labevolver,inner; add react)")
    parser.add_argument("--window", type=int, default=20, help="trials in the first/last windows (default 20)")
    parser.add_argument("--new-bottle-every", type=int, default=0, metavar="K", help="drift: a new bottle every K trials (default 0)")
    parser.add_argument("--lab-id", default="lab-1", help="lab id (its hidden profile)")
    parser.add_argument("--profile-seed", type=int, default=0, help="seed of the hidden profile")
    parser.add_argument("--targets", default=None, metavar="PH,PH,...", help="target pH values drawn per trial (default 4.5,5,5.5,8.5)")
    parser.add_argument("--curves", action="store_true", help="include every method's per-trial curve in the output")
    parser.add_argument("--streams", metavar="DIR", default=None, help="write each method's per-trial rows and extracted experience to DIR/METHOD.jsonl as it runs")
    parser.add_argument("--jobs", type=int, default=1, help="run the methods in this many processes at once (default 1: one after another)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    from labconsole.cluster import add_cluster_argument

    add_cluster_argument(parser)
    parser.add_argument("--sweep-db", metavar="FILE", default=None, help="gather every stream's curve and bank into this new DuckDB file (labconsole sql)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from labconsole.progress import ProgressBar, curve_progress
    from labconsole.experiments.continual import DEFAULT_TARGETS, EvolveConfig, run_evolution

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    targets = tuple(float(t) for t in args.targets.split(",")) if args.targets else DEFAULT_TARGETS
    out: dict[str, Any] = {"benchmark": NAME, "command": "labconsole " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else None,
                           "trials": args.trials, "window": args.window, "seed": args.seed, "methods": {}}
    runs = {}
    with tempfile.TemporaryDirectory(prefix="labconsole-bench-evolve-") as tmp:
        cfgs = {m: EvolveConfig.for_task("ph", trials=args.trials, seed=args.seed, method=m, lab=args.lab, lab_id=args.lab_id,
                                profile_seed=args.profile_seed, memory=str(Path(tmp) / f"{m}.duckdb"),
                                new_bottle_every=args.new_bottle_every, targets=targets,
                                stream=str(Path(args.streams) / f"{m}.jsonl") if args.streams else None) for m in methods}
        if args.streams:
            Path(args.streams).mkdir(parents=True, exist_ok=True)
            for cfg in cfgs.values():
                Path(cfg.stream).unlink(missing_ok=True)
        if args.cluster != "local" or args.sweep_db or args.seeds:
            from labconsole.arguments import parse_seeds
            from labconsole.experiments.sweep import by_method, run_streams

            seeds = parse_seeds(args.seeds) if args.seeds else [args.seed]
            streams = {(f"{m}-s{seed}" if len(seeds) > 1 else m): replace(cfg, seed=seed) for m, cfg in cfgs.items() for seed in seeds}
            from labconsole.cluster import ClusterError

            try:
                sweep = run_streams(streams, cluster=args.cluster, workdir=args.cluster_dir, progress=not args.quiet, sweep_db=args.sweep_db,
                                    tags={k: {"method": c.method, "seed": c.seed} for k, c in streams.items()})
            except (ClusterError, FileExistsError) as exc:
                raise SystemExit(f"bench evolve: {exc}") from None
            runs = by_method(sweep, methods)
            out.update(sweep.report(), seeds=seeds)
        elif args.jobs > 1:
            # One process per method (each owns its lab and its bank); spawned, so no MuJoCo or
            # GL state is inherited from this process.
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            print(f"bench evolve: {', '.join(methods)} in {min(args.jobs, len(methods))} processes", file=sys.stderr)
            with ProcessPoolExecutor(max_workers=min(args.jobs, len(methods)), mp_context=multiprocessing.get_context("spawn")) as pool:
                futures = {m: pool.submit(run_evolution, cfg) for m, cfg in cfgs.items()}
                for m in methods:
                    runs[m] = futures[m].result()
                    print(f"bench evolve: {m} done ({runs[m].wall_s:.0f} s)", file=sys.stderr)
        else:
            for method, cfg in cfgs.items():
                print(f"bench evolve: {method}", file=sys.stderr)
                with ProgressBar(cfg.trials, "evolve", disabled=args.quiet) as bar:
                    runs[method] = run_evolution(cfg, on_trial=curve_progress(bar))
    for method, r in runs.items():
        s = r.summary(args.window)
        entry = {"first": s["first"], "last": s["last"], "all": s["all"], "memory_size": s["memory_size"], "wall_s_per_trial": s["wall_s_per_trial"]}
        if args.curves:
            entry["curve"] = [row.to_dict() for row in r.rows]
        out["methods"][method] = entry
        out["lab"] = r.lab_name
    if "labevolver" in runs:
        ev = out["methods"]["labevolver"]["last"]
        out["labevolver_vs"] = {}
        for other in (m for m in runs if m != "labevolver"):
            o = out["methods"][other]["last"]
            out["labevolver_vs"][other] = {
                "additions": f"{o['additions']:.2f} -> {ev['additions']:.2f}",
                "pours": f"{o['pours']:.2f} -> {ev['pours']:.2f}",
                "lab_time_change": round(ev["lab_time_s"] / o["lab_time_s"] - 1.0, 3) if o["lab_time_s"] else None,
                "success_rate": f"{o['success_rate']:.2f} -> {ev['success_rate']:.2f}",
            }
    out["paper"] = PAPER
    return out
