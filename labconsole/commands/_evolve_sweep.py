"""``labconsole evolve --seeds 1-8 --cluster ray``: one continual stream per seed, through the executor."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """``--seeds``, ``--cluster``, ``--cluster-dir`` and ``--sweep-db`` for ``labconsole evolve``."""
    from labconsole.cluster.flags import add_cluster_argument

    parser.add_argument("--seeds", default=None, metavar="1-8",
                        help="run one stream per seed (e.g. 1-8 or 1,3,7), at once on a --cluster; --memory PATH then keeps "
                             "each seed's bank as PATH with .seedN before its suffix")
    add_cluster_argument(parser)
    parser.add_argument("--sweep-db", metavar="FILE", default=None,
                        help="gather every stream's curve and bank into this new DuckDB file (query it with labconsole sql)")


def seed_path(path: str | None, seed: int, several: bool) -> str | None:
    """``runs/lab1.duckdb`` -> ``runs/lab1.seed3.duckdb`` when a run has several seeds."""
    if path is None or not several:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}.seed{seed}{p.suffix}"))


def evolve_seeds(args: argparse.Namespace, cfg: Any, window: int, format_curve: Callable[[dict[str, Any]], str],
                 plot_curve: Callable[[Any, str], str]) -> int:
    """Run ``cfg`` once per seed on ``args.cluster``; print each curve (or one JSON object)."""
    from labconsole.arguments import parse_seeds
    from labconsole.cluster.executor import ClusterError
    from labconsole.experiments.sweep import run_streams

    try:
        seeds = parse_seeds(args.seeds) if args.seeds else [cfg.seed]
    except (argparse.ArgumentTypeError, ValueError) as exc:
        print(f"labconsole evolve: --seeds {args.seeds!r}: {exc}; use e.g. 1-8 or 1,3,7", file=sys.stderr)
        return 2
    several = len(seeds) > 1
    if args.plot and several:
        print("labconsole evolve: --plot draws one curve; with several --seeds use --sweep-db and plot from SQL", file=sys.stderr)
        return 2
    if args.sweep_db and Path(args.sweep_db).exists():
        print(f"labconsole evolve: --sweep-db {args.sweep_db} exists; the sweep file is written once: choose a new name", file=sys.stderr)
        return 2
    cfgs = {f"{cfg.method}-s{s}": replace(cfg, seed=s, memory=seed_path(cfg.memory, s, several), stream=seed_path(cfg.stream, s, several))
            for s in seeds}
    banks = {k: c.memory for k, c in cfgs.items() if c.memory}
    try:
        sweep = run_streams(cfgs, cluster=args.cluster, workdir=args.cluster_dir, progress=not args.quiet, sweep_db=args.sweep_db,
                            tags={k: {"method": c.method, "seed": c.seed} for k, c in cfgs.items()}, banks=banks)
    except ClusterError as exc:
        print(f"labconsole evolve: {exc}", file=sys.stderr)
        return 1
    runs = [sweep.runs[k] for k in cfgs if k in sweep.runs]
    out: dict[str, Any] = {"runs": [r.to_dict(window=window) for r in runs], **sweep.report()}
    if args.plot and runs:
        out["plot"] = plot_curve(runs[0], args.plot)
    if args.json:
        print(json.dumps(out, indent=2, default=str))
    else:
        for r in out["runs"]:
            print(format_curve(r) + "\n")
        print(f"{len(runs)}/{len(cfgs)} streams finished on {sweep.cluster.get('executor')} in {sweep.wall_s:.0f} s"
              + (f"; sweep file {sweep.sweep_db}" if sweep.sweep_db else ""))
    for key, error in sweep.failed.items():
        print(f"labconsole evolve: stream {key} failed: {error}", file=sys.stderr)
    return 1 if sweep.failed else 0
