"""``labconsole bench alfworld``: the household comparison on one shuffled train stream.

Every method plays the same shuffled ``train`` games (offline player by default); each
learning method's bank is then frozen and the method plays ``valid_unseen``. Figures:
cumulative Success@20, memory size at tasks 100/250/500, Success@20 on valid_unseen, the
agent's own cost per step (p50/p95, without the game's step). ``--out`` writes the JSON after
every few tasks, so a long run that is stopped still leaves its figures; ``--merge`` combines
the files of runs done one method per process.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

NAME = "alfworld"
HELP = "ALFWorld: Success@20 and memory size of act/react/memp/labevolver on one shuffled train stream, then valid_unseen"
DEFAULT_METHODS = "react,memp,labevolver,labevolver_no_forgetting"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tasks", type=int, default=500, help="train tasks per method (default 500)")
    p.add_argument("--seed", type=int, default=1, help="shuffle seed of the train stream (default 1)")
    p.add_argument("--methods", default=DEFAULT_METHODS, help=f"comma-separated (default {DEFAULT_METHODS})")
    p.add_argument("--eval-games", type=int, default=134, help="valid_unseen games per frozen bank (default all 134; 0: skip)")
    p.add_argument("--max-steps", type=int, default=20, help="step budget per task (Success@N; default 20)")
    p.add_argument("--out", default=None, metavar="FILE", help="write the figures as JSON here (also while running)")
    p.add_argument("--merge", nargs="+", default=None, metavar="FILE", help="combine --out files of earlier runs instead of running")
    p.add_argument("--plot", default=None, metavar="FILE", help="PNG of every method's cumulative Success@20 and memory size (with --merge of stream outputs)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--force", action="store_true", help="replace an existing --out or --plot file (never a --merge input, never through a symlink)")


class _Figures:
    """``--out``: the figures, rewritten whole as the run goes (checked before the first game)."""

    def __init__(self, args: argparse.Namespace) -> None:
        from labconsole.outputs import RewrittenOutput, check_output

        inputs = list(args.merge or [])
        if getattr(args, "plot", None):
            check_output(args.plot, inputs=[*inputs, args.out], force=args.force)
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        self.file = RewrittenOutput(args.out, inputs=[*inputs, getattr(args, "plot", None)], force=args.force) if args.out else None

    def __call__(self, figures: dict[str, Any]) -> None:
        if self.file is not None:
            self.file.write_text(json.dumps(figures, indent=2, default=str))


def _method_figures(stream: Any, evaluation: Any | None) -> dict[str, Any]:
    s = stream.summary()
    out = {"train_tasks": s["tasks"], "train_success_at_20_pct": s["success_at_20_pct"], "memory_size": s["memory_size"],
           "memory_at": s["memory_at"], "train_by_type_pct": s["success_by_type_pct"],
           "agent_step_ms_p50": s["agent_step_ms_p50"], "agent_step_ms_p95": s["agent_step_ms_p95"],
           "agent_step_cpu_ms_p50": s["agent_step_cpu_ms_p50"], "agent_step_cpu_ms_p95": s["agent_step_cpu_ms_p95"],
           "episode_overhead_ms_p50": s["episode_overhead_ms_p50"], "episode_overhead_ms_p95": s["episode_overhead_ms_p95"],
           "train_wall_s": s["wall_s"], "curve": [[r.task, r.won, r.memory_size] for r in stream.rows]}
    if evaluation is not None:
        e = evaluation.summary()
        out.update({"valid_unseen_games": e["tasks"], "valid_unseen_success_at_20_pct": e["success_at_20_pct"],
                    "valid_unseen_by_type_pct": e["success_by_type_pct"], "eval_wall_s": e["wall_s"]})
    return out


def _merge_cli_run(merged: dict[str, Any], data: dict[str, Any]) -> None:
    cfg, s = data["config"], data["summary"]
    m = merged["methods"].setdefault(cfg["method"], {})
    if not (cfg.get("frozen") or cfg["split"] != "train"):
        merged.setdefault("_curves", {})[cfg["method"]] = [(r["task"], r["cumulative_success"], r["memory_size"]) for r in data["curve"]]
    if cfg.get("frozen") or cfg["split"] != "train":
        m.update({"valid_unseen_games": s["tasks"], "valid_unseen_success_at_20_pct": s["success_at_20_pct"],
                  "valid_unseen_by_type_pct": s["success_by_type_pct"], "eval_wall_s": s["wall_s"], "eval_split": cfg["split"]})
        return
    m.update({"train_tasks": s["tasks"], "train_success_at_20_pct": s["success_at_20_pct"], "memory_size": s["memory_size"],
              "memory_at": s["memory_at"], "train_by_type_pct": s["success_by_type_pct"],
              "agent_step_ms_p50": s["agent_step_ms_p50"], "agent_step_ms_p95": s["agent_step_ms_p95"],
              "agent_step_cpu_ms_p50": s.get("agent_step_cpu_ms_p50"), "agent_step_cpu_ms_p95": s.get("agent_step_cpu_ms_p95"),
              "episode_overhead_ms_p50": s["episode_overhead_ms_p50"], "episode_overhead_ms_p95": s["episode_overhead_ms_p95"],
              "train_wall_s": s["wall_s"], "seed": cfg["seed"]})
    for n in (25, 50, 100, 250):
        rows = data["curve"][:n]
        if len(rows) == n:
            m.setdefault("success_at_task_pct", {})[str(n)] = rows[-1]["cumulative_success"]
            m.setdefault("memory_at_task", {})[str(n)] = rows[-1]["memory_size"]


def _plot(curves: dict[str, list[tuple[int, float, int]]], path: str, force: bool = False, inputs: list[str] | None = None) -> str:
    import matplotlib

    from labconsole.outputs import write_output

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for name, rows in sorted(curves.items()):
        ax[0].plot([r[0] for r in rows], [r[1] for r in rows], label=name)
        ax[1].plot([r[0] for r in rows], [r[2] for r in rows], label=name)
    ax[0].set_ylabel("cumulative Success@20 (%)")
    ax[1].set_ylabel("memory size")
    ax[1].set_xlabel("train task")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    try:
        write_output(path, fig.savefig, inputs=inputs or [], force=force)
    finally:
        plt.close(fig)
    return path


def table(figures: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for name, m in figures.get("methods", {}).items():
        at = m.get("memory_at", {})
        rows.append({"method": name, "tasks": m.get("train_tasks"), "S@20_train": m.get("train_success_at_20_pct"),
                     "mem@100": at.get("100"), "mem@250": at.get("250"), "mem@500": at.get("500"), "mem_end": m.get("memory_size"),
                     "S@20_unseen": m.get("valid_unseen_success_at_20_pct"), "games": m.get("valid_unseen_games"),
                     "step_p50_ms": m.get("agent_step_ms_p50"), "step_p95_ms": m.get("agent_step_ms_p95"),
                     "cpu_p95_ms": m.get("agent_step_cpu_ms_p95")})
    return rows


def run(args: argparse.Namespace) -> dict[str, Any]:
    _write = _Figures(args)
    if args.merge:
        merged: dict[str, Any] = {"methods": {}}
        for f in args.merge:
            data = json.loads(Path(f).read_text())
            if "summary" in data:  # the --out file of `labconsole alfworld stream` or `eval`
                _merge_cli_run(merged, data)
                continue
            merged.setdefault("config", data.get("config"))
            merged["methods"].update(data.get("methods", {}))
        merged["table"] = table(merged)
        curves = merged.pop("_curves", {})
        if getattr(args, "plot", None) and curves:
            merged["plot"] = _plot(curves, args.plot, args.force, list(args.merge))
        _write(merged)
        return merged
    from labconsole.experiments.alfworld import StreamConfig, open_bank, open_world, run_eval, run_stream, task_order
    from agents.household.methods import get_household_method

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        get_household_method(m)  # fail on a typo before the first game
    figures: dict[str, Any] = {"config": {"tasks": args.tasks, "seed": args.seed, "policy": "planner", "max_steps": args.max_steps,
                                          "eval_games": args.eval_games}, "methods": {}}
    train = open_world("train")
    games = task_order(train.game_ids(), args.tasks, args.seed)
    unseen = open_world("valid_unseen") if args.eval_games else None
    try:
        for name in methods:
            method = get_household_method(name)
            bank = open_bank(None, method) if method.learns else None
            cfg = StreamConfig(split="train", tasks=args.tasks, seed=args.seed, method=name, max_steps=args.max_steps)
            partial: dict[str, Any] = {}

            def progress(row: Any, name: str = name) -> None:
                print(f"[{name}] task {row.task}/{args.tasks}: {'won' if row.won else 'lost'} in {row.steps}  "
                      f"S@20 {row.cumulative_success:.1f}%  mem {row.memory_size}", file=sys.stderr, flush=True)
                if row.task % 10 == 0 and args.out:
                    partial["rows"] = partial.get("rows", 0) + 10
                    figures["methods"][name] = {"train_tasks": row.task, "train_success_at_20_pct": row.cumulative_success,
                                                "memory_size": row.memory_size, "running": True}
                    _write(figures)

            stream = run_stream(cfg, world=train, bank=bank, games=games, on_task=progress)
            figures["methods"][name] = _method_figures(stream, None)
            _write(figures)
            if unseen is not None:
                ecfg = StreamConfig(split="valid_unseen", method=name, max_steps=args.max_steps)
                evaluation = run_eval(ecfg, games_limit=args.eval_games, world=unseen, bank=bank)
                figures["methods"][name] = _method_figures(stream, evaluation)
                _write(figures)
            if bank is not None:
                bank.close()
    finally:
        train.close()
        if unseen is not None:
            unseen.close()
    figures["table"] = table(figures)
    _write(figures)
    return figures
