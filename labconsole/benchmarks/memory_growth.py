"""Memory size over a long trial stream: with forgetting, without, and storing everything.

Two modes:

- ``--mode trials`` (default): LabEvolver runs ``--trials`` pH trials twice on the same lab and
  plan, once with the bank's forgetting and once without; "store everything" is the count of
  every record the Strategist extracted (what a bank without merging or forgetting would hold).
  Success rates come from those real trials. ``--lab chemistry`` (default here: 500 MuJoCo
  trials take hours) is the chemistry-only bench; ``--lab mujoco`` the MuJoCo one.
- ``--mode replay --stream FILE``: no trials at all. A stream written by
  ``labconsole evolve --stream FILE`` (each trial's extracted records, used ids and outcome) is
  folded into fresh banks with and without forgetting. Fast, and labelled as a replay: outcome
  votes follow the recorded run, so success is the recorded one for both, and a record that the
  replayed bank merged away cannot be reinforced later.

Target (issue 5): <= 300 records after 500 trials, success no worse than without forgetting.
The paper's figures: 281 with forgetting, 372 without, 1177 storing everything.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

NAME = "memory_growth"
HELP = "memory size over a trial stream with and without forgetting, and a store-everything baseline"
PAPER = {"with_forgetting": 281, "without_forgetting": 372, "store_everything": 1177, "trials": 500}
TARGET = {"max_records_after_500": 300, "success": "no worse than without forgetting"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int, default=500, help="length of the stream (default 500)")
    parser.add_argument("--mode", choices=["trials", "replay"], default="trials", help="trials (run them) or replay (a recorded --stream)")
    parser.add_argument("--lab", choices=["chemistry", "mujoco"], default="chemistry", help="trials mode: chemistry (default, no robot physics) or mujoco")
    parser.add_argument("--stream", metavar="FILE", default=None, help="replay mode: the stream to replay; trials mode: also write the forgetting run's stream here")
    parser.add_argument("--seed", type=int, default=1, help="run seed (default 1)")
    parser.add_argument("--new-bottle-every", type=int, default=25, metavar="K", help="drift: a new bottle every K trials (default 25; 0: never)")
    parser.add_argument("--every", type=int, default=50, help="report sizes every this many trials (default 50)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    from labconsole.cluster import add_cluster_argument

    add_cluster_argument(parser)


def run(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {"benchmark": NAME, "mode": args.mode, "command": "labconsole " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else None}
    if args.mode == "replay":
        if not args.stream:
            raise SystemExit("bench memory_growth --mode replay needs --stream FILE (written by labconsole evolve --stream FILE)")
        out.update(replay(Path(args.stream), args.trials, args.every))
    else:
        out.update(run_trials(args))
    out["target"], out["paper"] = TARGET, PAPER
    wf, wo = out["with_forgetting"], out["without_forgetting"]
    out["target_met"] = {"size": wf["final_size"] <= 300, "success": wf.get("success_rate") is not None and wf["success_rate"] >= (wo.get("success_rate") or 0.0)}
    return out


def _sizes_at(sizes: list[int], every: int) -> dict[str, int]:
    return {str(i): sizes[i - 1] for i in range(every, len(sizes) + 1, every)} | ({str(len(sizes)): sizes[-1]} if sizes else {})


def _cumulative(xs: list[int]) -> list[int]:
    out, total = [], 0
    for x in xs:
        total += x
        out.append(total)
    return out


def run_trials(args: argparse.Namespace) -> dict[str, Any]:
    from labconsole.progress import ProgressBar, curve_progress
    from labconsole.experiments.continual import EvolveConfig, run_evolution

    res: dict[str, Any] = {"trials": args.trials, "new_bottle_every": args.new_bottle_every}
    with tempfile.TemporaryDirectory(prefix="labconsole-bench-memory-") as tmp:
        cfgs = {key: EvolveConfig.for_task("ph", trials=args.trials, seed=args.seed, method="labevolver", lab=args.lab,
                                  memory=str(Path(tmp) / f"{key}.duckdb"), new_bottle_every=args.new_bottle_every,
                                  forgetting=forgetting, max_records=None, stream=args.stream if forgetting else None)
                for key, forgetting in (("with_forgetting", True), ("without_forgetting", False))}
        done = {}
        if args.cluster != "local":
            from labconsole.experiments.sweep import run_streams

            from labconsole.cluster import ClusterError

            try:
                sweep = run_streams(cfgs, cluster=args.cluster, workdir=args.cluster_dir, progress=not args.quiet)
            except ClusterError as exc:
                raise SystemExit(f"bench memory_growth: {exc}") from None
            if sweep.failed:
                raise SystemExit(f"bench memory_growth: stream(s) failed on the cluster: {sweep.failed}")
            done = sweep.runs
            res["cluster"] = sweep.report()["cluster"]
        for key, cfg in cfgs.items():
            forgetting = cfg.forgetting
            if key in done:
                r = done[key]
            else:
                print(f"bench memory_growth: {key.replace('_', ' ')}", file=sys.stderr)
                with ProgressBar(cfg.trials, "evolve", disabled=args.quiet) as bar:
                    r = run_evolution(cfg, on_trial=curve_progress(bar))
            sizes = [row.memory_size for row in r.rows]
            n = len(r.rows)
            last = r.rows[-min(100, n):]
            res[key] = {"final_size": sizes[-1], "max_size": max(sizes), "sizes_at": _sizes_at(sizes, args.every),
                        "success_rate": round(sum(x.success for x in r.rows) / n, 3),
                        "success_last_100": round(sum(x.success for x in last) / len(last), 3),
                        "additions_last_100": round(sum(x.additions for x in last) / len(last), 3),
                        "wall_s_per_trial": round(r.wall_s / n, 3)}
            if forgetting:
                stored = _cumulative([row.extracted for row in r.rows])
                res["store_everything"] = {"final_size": stored[-1], "sizes_at": _sizes_at(stored, args.every),
                                           "note": "every record the Strategist extracted in the with-forgetting run"}
            res["lab"] = r.lab_name
    return res


def replay(path: Path, trials: int, every: int) -> dict[str, Any]:
    from memory import Experience, ExperienceBank

    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    if not rows:
        raise SystemExit(f"{path}: empty stream")
    rows = rows[:trials]
    res: dict[str, Any] = {"lab": f"replay of {path} (no trials run: outcomes as recorded)", "trials": len(rows)}
    if len(rows) < trials:
        res["note"] = f"the stream holds {len(rows)} trials, fewer than --trials {trials}"
    success_rate = round(sum(bool(r["success"]) for r in rows) / len(rows), 3)
    for key, forgetting in (("with_forgetting", True), ("without_forgetting", False)):
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="labconsole-replay-") as tmp, ExperienceBank(Path(tmp) / "b.duckdb", max_records=None, forgetting=forgetting) as bank:
            sizes = []
            for r in rows:
                new = [Experience.from_dict(e) for e in r["new"]]
                bank.maintain(new, r.get("used", []), bool(r["success"]), r["trial_id"])
                sizes.append(int(bank.sql("SELECT count(*) FROM experiences")[1][0][0]))
        res[key] = {"final_size": sizes[-1], "max_size": max(sizes), "sizes_at": _sizes_at(sizes, every),
                    "success_rate": success_rate, "success_note": "as recorded (a replay cannot change outcomes)",
                    "replay_s": round(time.perf_counter() - t0, 2)}
    stored = _cumulative([len(r["new"]) for r in rows])
    res["store_everything"] = {"final_size": stored[-1], "sizes_at": _sizes_at(stored, every)}
    return res
