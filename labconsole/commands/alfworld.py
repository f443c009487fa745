"""``labconsole alfworld``: the household agent on ALFWorld text games.

    labconsole alfworld setup                       verify and unpack the games (once)
    labconsole alfworld stream --tasks 500 --split train --seed 1 --method labevolver \\
        --policy planner --memory runs/alf.duckdb --json --plot curve.png
    labconsole alfworld eval --split valid_unseen --games 134 --memory runs/alf.duckdb --json

``stream`` plays shuffled games with the bank carried over (cumulative Success@20 and memory
size per task); ``eval`` plays a split with the bank frozen. Progress goes to stderr, the
figures to stdout (a table, or JSON with ``--json``). See docs/alfworld.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable

from labconsole.commands._errors import guarded, usage
from labconsole.commands._llm_args import add_llm_arguments, close_cassette, llm_from_args, open_cassette
from labconsole.progress import ProgressBar


def _data_error() -> type[BaseException]:
    from sim.alfworld import AlfworldDataError

    return AlfworldDataError


def _bank_error() -> type[BaseException]:
    from memory import BankError

    return BankError


def _llm_error() -> type[BaseException]:
    from agents.policies.llm_client import LLMError

    return LLMError


errors = guarded(_data_error, _bank_error, _llm_error)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("alfworld", help="the household agent on ALFWorld text games: setup, stream, eval, play",
                              description="The same outer loop on ALFWorld (alfworld 0.4.2 text games): continual streams, frozen-bank "
                                          "evaluation, and one game played in the console (play).")
    sub = p.add_subparsers(dest="alfworld_command", metavar="COMMAND")
    s = sub.add_parser("setup", help="verify the game archive's SHA256SUMS and unpack it under the user's cache folder")
    s.add_argument("--archive-dir", default=None, help="folder with the archive and SHA256SUMS (default: ../shared/alfworld beside the repository)")
    s.set_defaults(func=handle_setup)
    st = sub.add_parser("stream", help="play N shuffled games with the bank carried over; cumulative Success@20 and memory size")
    _common(st)
    st.add_argument("--tasks", type=int, default=500, help="games to play (default 500)")
    st.add_argument("--split", default="train", help="split to draw the games from (default train)")
    st.add_argument("--method", default="labevolver", help="act, react, memp, labevolver (default) or labevolver_no_forgetting")
    st.add_argument("--no-forgetting", action="store_true", help="labevolver without the bank's decay (same as --method labevolver_no_forgetting)")
    st.add_argument("--time-limit-s", type=float, default=None, help="stop after the game that passes this many seconds (report what ran)")
    st.add_argument("--plot", metavar="FILE", default=None, help="PNG of the cumulative Success@20 and the memory size (matplotlib)")
    st.set_defaults(func=handle_stream)
    ev = sub.add_parser("eval", help="play a split with the bank frozen; Success@20")
    _common(ev)
    ev.add_argument("--split", default="valid_unseen", help="split (default valid_unseen: the 134 out-of-distribution games)")
    ev.add_argument("--games", type=int, default=None, help="play a seeded sample of this many games (default all)")
    ev.add_argument("--method", default="labevolver", help="method whose retrieval reads the bank (default labevolver)")
    ev.set_defaults(func=handle_eval)
    pl = sub.add_parser("play", help="one game in the console: text state, proposal, gate verdict, retrieved experience; approve/veto/edit",
                        description="Play one game with a person deciding each command in the console. When stdout is not a terminal "
                                    "(a pipe, a file) the game is played without the console, every command the gate passes approved, "
                                    "one line per step on stdout; exit 0 won, 3 lost.")
    pl.add_argument("--split", default="valid_unseen", help="split (default valid_unseen)")
    pl.add_argument("--game", type=int, default=1, help="which game of the seeded order (default 1)")
    pl.add_argument("--seed", type=int, default=1, help="shuffle seed (default 1)")
    pl.add_argument("--method", default="labevolver", help="method (default labevolver)")
    pl.add_argument("--memory", default=None, metavar="FILE", help="experience bank to retrieve from and learn into")
    pl.add_argument("--max-steps", type=int, default=20, help="commands (default 20)")
    pl.set_defaults(func=handle_play)
    p.set_defaults(func=lambda args: usage(p))


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=1, help="shuffle seed (default 1): every method gets the same order")
    p.add_argument("--policy", choices=["planner", "llm"], default="planner", help="planner (offline player, default) or llm")
    p.add_argument("--memory", default=None, metavar="FILE", help="DuckDB experience bank (default: in memory for this run)")
    p.add_argument("--max-steps", type=int, default=20, help="commands per game (Success@N; default 20)")
    p.add_argument("--record", default=None, metavar="DIR", help="MCAP recording of each game into DIR")
    p.add_argument("--out", default=None, metavar="FILE", help="also write the JSON figures to FILE (after every game, each time whole); "
                   "an existing file is kept unless --force")
    p.add_argument("--force", action="store_true", help="replace an existing --out or --plot file (never an input, never through a symlink)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_llm_arguments(p)


def _config(args: argparse.Namespace, split: str, tasks: int, method: str) -> Any:
    from agents.household.methods import get_household_method
    from labconsole.experiments.alfworld import StreamConfig

    get_household_method(method)
    llm = llm_from_args(args) if args.policy == "llm" else {}
    if (args.llm_record or args.llm_replay) and args.policy != "llm":
        raise ValueError("--llm-record/--llm-replay record a model's requests: they need --policy llm")
    return StreamConfig(split=split, tasks=tasks, seed=args.seed, method=method, policy=args.policy, memory=args.memory,
                        max_steps=args.max_steps, record=args.record, llm=llm)


@errors
def handle_setup(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sim.alfworld import ensure_data

    root = ensure_data(Path(args.archive_dir) if args.archive_dir else None)
    print(f"ALFWorld games at {root} (export ALFWORLD_DATA={root} to point other tools at them)")
    return 0


def _task_progress(bar: ProgressBar, out: Any, run_ref: list[Any]) -> Any:
    """An ``on_task`` callback: the running Success@20 and memory size on the bar, and the run so
    far written to ``out`` (a ``RewrittenOutput``) after every game (a long stream can be read
    while it runs)."""

    def update(row: Any) -> None:
        bar.advance(f"S@20 {row.cumulative_success:.1f}%  mem {row.memory_size}  last: {row.task_type} {'won' if row.won else 'lost'} in {row.steps}")
        if out is not None and run_ref:
            out.write_text(json.dumps(run_ref[0].to_dict(), indent=2, default=str))

    return update


def _outputs(args: argparse.Namespace, command: str) -> tuple[Any, int | None]:
    """The ``--out`` file (checked before any game runs) and ``--plot`` checked likewise;
    (out or None, None), or (None, exit status 2) after saying what is wrong."""
    from labconsole.outputs import OutputError, RewrittenOutput, check_output

    inputs = [args.memory]
    if args.out:
        from pathlib import Path

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)  # a run's folder, as the docs' examples name it
    try:
        if getattr(args, "plot", None):
            check_output(args.plot, inputs=[*inputs, args.out], force=args.force)
        return (RewrittenOutput(args.out, inputs=[*inputs, getattr(args, "plot", None)], force=args.force) if args.out else None), None
    except OutputError as exc:
        print(f"labconsole alfworld {command}: {exc}", file=sys.stderr)
        return None, 2


def _open_cassette(args: argparse.Namespace, command: str) -> tuple[Any, int | None]:
    """The stream's cassette (None without --llm-record/--llm-replay), checked before any game
    runs; (cassette, None), or (None, exit status) after saying why."""
    from agents.policies.cassette import CassetteError

    try:
        return open_cassette(args), None
    except (ValueError, CassetteError) as exc:
        print(f"labconsole alfworld {command}: {exc}", file=sys.stderr)
        return None, 2 if isinstance(exc, ValueError) else 1


def _with_cassette(cassette: Any, command: str, play: Callable[[Any], Any]) -> tuple[Any, int | None]:
    """Run ``play(track)`` with the stream's one cassette track (``stream``, as evolve's) and
    close the cassette; (the run, None), or (None, 1) after saying why."""
    from agents.policies.cassette import CassetteError

    prog = f"labconsole alfworld {command}"
    try:
        run = play(cassette.track("stream") if cassette is not None else None)
    except CassetteError as exc:  # a replay that met a request the cassette does not hold
        print(f"{prog}: {exc}", file=sys.stderr)
        return None, 1
    return (None, 1) if close_cassette(cassette, prog) else (run, None)


def _print(args: argparse.Namespace, run: Any, out_file: Any, extra: dict[str, Any] | None = None) -> None:
    out = run.to_dict()
    out.update(extra or {})
    if out_file is not None:
        out_file.write_text(json.dumps(out, indent=2, default=str))
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return
    s = out["summary"]
    c = out["config"]
    print(f"{c['method']} on {c['split']} ({c['policy']}), seed {c['seed']}: {s['tasks']} games, Success@{c['max_steps']} {s['success_at_20_pct']}%")
    print("  by type: " + ", ".join(f"{k} {v}%" for k, v in s["success_by_type_pct"].items()))
    print(f"  memory size {s['memory_size']}" + (f" (at tasks {s['memory_at']})" if s["memory_at"] else ""))
    print(f"  agent step cost p50 {s['agent_step_ms_p50']} ms, p95 {s['agent_step_ms_p95']} ms wall "
          f"({s['agent_step_cpu_ms_p50']} / {s['agent_step_cpu_ms_p95']} ms CPU); per-episode retrieval+maintenance p50 {s['episode_overhead_ms_p50']} ms")
    print(f"  gate intercepts {s['gate_intercepts']}, parse retries {s['parse_retries']}, wall {s['wall_s']} s")
    if s.get("llm"):
        m = s["llm"]
        print(f"  model: {m['requests']} requests, {m['prompt_tokens']} prompt + {m['completion_tokens']} completion tokens, "
              f"{m['latency_s']:.1f} s waiting, {m['parse_failures']} parse failures, {m['errors']} errors")
    if "plot" in out:
        print(f"  plot: {out['plot']}")


@errors
def handle_stream(args: argparse.Namespace) -> int:
    from labconsole.experiments.alfworld import run_stream

    if args.tasks < 1:
        print("labconsole alfworld stream: --tasks must be at least 1", file=sys.stderr)
        return 2
    method = "labevolver_no_forgetting" if args.no_forgetting else args.method
    try:
        cfg = _config(args, args.split, args.tasks, method)
    except ValueError as exc:
        print(f"labconsole alfworld stream: {exc}", file=sys.stderr)
        return 2
    if cfg.memory is None and method not in ("act", "react"):
        print("labconsole alfworld stream: no --memory given: the bank lives in memory for this run only", file=sys.stderr)
    out_file, status = _outputs(args, "stream")
    if status is None:
        cassette, status = _open_cassette(args, "stream")
    if status is not None:
        return status
    ref: list[Any] = []
    with ProgressBar(cfg.tasks, f"{method}", disabled=args.quiet) as bar:
        try:
            run, status = _with_cassette(cassette, "stream", lambda track: run_stream(
                cfg, on_task=_task_progress(bar, out_file, ref), on_start=ref.append, time_limit_s=args.time_limit_s, cassette=track))
        except ValueError as exc:
            print(f"labconsole alfworld stream: {exc}", file=sys.stderr)
            return 2
    if status is not None:
        return status
    extra = {}
    if args.plot:
        extra["plot"] = plot_stream(run, args.plot, inputs=[args.memory, args.out], force=args.force)
    _print(args, run, out_file, extra)
    return 0


@errors
def handle_eval(args: argparse.Namespace) -> int:
    from labconsole.experiments.alfworld import run_eval

    try:
        cfg = _config(args, args.split, args.games or 0, args.method)
    except ValueError as exc:
        print(f"labconsole alfworld eval: {exc}", file=sys.stderr)
        return 2
    if cfg.memory is None and args.method not in ("act", "react"):
        print("labconsole alfworld eval: no --memory given: the frozen bank is empty", file=sys.stderr)
    out_file, status = _outputs(args, "eval")
    if status is None:
        cassette, status = _open_cassette(args, "eval")
    if status is not None:
        return status
    ref: list[Any] = []
    with ProgressBar(args.games or 134, f"eval {args.method}", disabled=args.quiet) as bar:
        run, status = _with_cassette(cassette, "eval", lambda track: run_eval(
            cfg, games_limit=args.games, on_task=_task_progress(bar, out_file, ref), on_start=ref.append, cassette=track))
    if status is not None:
        return status
    _print(args, run, out_file)
    return 0


@errors
def handle_play(args: argparse.Namespace) -> int:
    from agents.household.episode import HouseholdEpisode
    from agents.household.methods import get_household_method
    from agents.household.outer import outer_loop
    from agents.household.policy import PlannerPolicy
    from labconsole.app.screens.alfworld import AlfworldApp
    from labconsole.experiments.alfworld import open_bank, open_world, task_order

    try:
        method = get_household_method(args.method)
    except ValueError as exc:
        print(f"labconsole alfworld play: {exc}", file=sys.stderr)
        return 2
    world = open_world(args.split)
    if not 1 <= args.game <= len(world.game_ids()):
        print(f"labconsole alfworld play: --game must be 1..{len(world.game_ids())}", file=sys.stderr)
        return 2
    game = task_order(world.game_ids(), args.game, args.seed)[-1]
    bank = open_bank(args.memory, method) if method.learns else None
    after = outer_loop(method, bank) if bank is not None else None

    def run(approver: Any, subscriber: Any) -> Any:
        return HouseholdEpisode(world, PlannerPolicy(), method, bank=bank, after=after, approver=approver, max_steps=args.max_steps,
                                seed=args.seed, subscribers=[subscriber]).run(game)

    try:
        if not sys.stdout.isatty():
            # A console drawn into a pipe waits for keys no one types: play it plainly instead.
            print("labconsole alfworld play: stdout is not a terminal, so the game is played without the console "
                  "(every command the gate passes is approved)", file=sys.stderr)
            result = run(None, _print_step)
            print(f"{'won' if result.won else 'lost'} {result.game} in {result.steps} steps ({result.gate_intercepts} gate intercepts)")
            return 0 if result.won else 3
        AlfworldApp(run).run()
    finally:
        if bank is not None:
            bank.close()
        world.close()
    return 0


def _print_step(event: dict[str, Any]) -> None:
    """One line per command and what the world answered (``alfworld play`` into a pipe)."""
    data = event.get("data") or {}
    if event.get("type") == "trial.start":
        print(f"goal: {data.get('goal_text')}", flush=True)
    elif event.get("type") == "dispatch":
        print(f"{event.get('step', 0):>3} > {data.get('command')}\n      {' '.join(str(data.get('observation', '')).split())[:200]}", flush=True)


def plot_stream(run: Any, path: str, *, inputs: list[Any] | None = None, force: bool = False) -> str:
    """Cumulative Success@20 and memory size per task, as a PNG (matplotlib), written whole."""
    import matplotlib

    from labconsole.outputs import write_output

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = [r.task for r in run.rows]
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    ax[0].plot(xs, [r.cumulative_success for r in run.rows])
    ax[0].set_ylabel("cumulative Success@20 (%)")
    ax[0].set_title(f"{run.config.method} on {run.config.split}, seed {run.config.seed}")
    ax[1].plot(xs, [r.memory_size for r in run.rows])
    ax[1].set_ylabel("memory size")
    ax[1].set_xlabel("task")
    fig.tight_layout()
    try:
        write_output(path, fig.savefig, inputs=inputs or [], force=force)
    finally:
        plt.close(fig)
    return path
