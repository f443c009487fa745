"""``labconsole evolve``: N trials of one lab with the outer evolution loop, and its learning curve.

    labconsole evolve --task ph --trials 50 --seed 1 --memory runs/lab1.duckdb --json
    labconsole evolve --trials 100 --lab chemistry --new-bottle-every 25 --plot curve.png

Progress goes to stderr (a rich progress bar); the curve (one row per trial: success, additions,
gate intercepts, lab time, memory size) goes to stdout as a table, or as JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import signal
import sys
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from labconsole.commands.run import add_trial_arguments
from labconsole.progress import ProgressBar, curve_progress

if TYPE_CHECKING:
    from labconsole.experiments.continual import EvolveConfig

COLUMNS = (("trial", "{:>5}"), ("target_ph", "{:>6.2f}"), ("initial_ph", "{:>6.2f}"), ("success", "{!s:>5}"), ("additions", "{:>4}"),
           ("pours", "{:>5}"), ("gate_intercepts", "{:>4}"), ("lab_time_s", "{:>7.0f}"), ("first_dose_error_ph", "{:>+6.2f}"), ("used", "{:>4}"),
           ("memory_size", "{:>4}"), ("memory_changes", "{:>4}"))
HEADERS = ("trial", "target", "pH0", "ok", "adds", "pours", "gate", "lab_s", "dose1", "used", "mem", "chg")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "evolve",
        help="run N trials of one lab with the outer evolution loop; print the learning curve",
        description="Run N trials of one lab (goals and starting samples drawn per trial from --seed, optional new "
                    "bottles), each followed by experience extraction and bank maintenance, and print the per-trial "
                    "learning curve: success, additions, gate intercepts, lab time, memory size.",
    )
    add_trial_arguments(p)
    for action in p._actions:  # the shared flags mean something slightly different here
        if action.dest == "seed":
            action.help = "run seed: each trial's goal, sample and noise follow from it and the trial number (default 1)"
        elif action.dest == "target":
            action.help = "fix the target pH of every trial (default: drawn per trial from --targets)"
    p.add_argument("--trials", type=int, default=20, help="number of trials (default 20)")
    p.add_argument("--start", type=int, default=None, metavar="N",
                   help="number of the first trial (default 1, or after the last trial of this run the --memory bank holds: a killed run "
                        "goes on where it stopped): the plan of trial N is the same in every run")
    p.add_argument("--lab", choices=["mujoco", "chemistry"], default="mujoco",
                   help="mujoco: the MuJoCo bench (default; ~10-30 s a trial); chemistry: the chemistry-only bench "
                        "(same hidden profile and chemistry, no robot physics, ~1 s a trial)")
    p.add_argument("--new-bottle-every", type=int, default=0, metavar="K", help="drift: a new reagent bottle every K trials (default 0: never)")
    p.add_argument("--targets", default=None, metavar="PH,PH,...", help="target pH values drawn per trial (default 4.5,5,5.5,8.5; --target fixes one)")
    p.add_argument("--fixed-sample", action="store_true", help="hand out the lab's own sample every trial (default: its buffer ratio varies per trial)")
    p.add_argument("--no-forgetting", action="store_true", help="switch the bank's decay off (to see what forgetting buys)")
    p.add_argument("--strategist", choices=["deterministic", "llm"], default="deterministic", help="experience extractor (llm: texts by the --llm-* endpoint)")
    p.add_argument("--record", metavar="DIR", default=None, help="MCAP recording of each trial into DIR")
    p.add_argument("--stream", metavar="FILE", default=None, help="append each trial's extracted experience as JSON lines (for bench memory_growth --replay); "
                   "a regular file only, never through a symlink")
    p.add_argument("--window", type=int, default=20, help="trials in the first/last summary windows (default 20); shrunk to half the trials, "
                   "with a note, so the two windows never share a trial")
    p.add_argument("--plot", metavar="FILE", default=None, help="plot the curve with matplotlib into FILE.png (or .svg, .pdf); other names are refused; "
                   "an existing file is kept unless --force (never an input, never through a symlink)")
    p.add_argument("--force", action="store_true", help="replace an existing --plot file (written whole, then renamed into place)")
    p.add_argument("--json", action="store_true", help="print the curve and summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from labconsole.commands._evolve_sweep import add_sweep_arguments

    add_sweep_arguments(p)
    p.set_defaults(func=handle)


def config_from_args(args: argparse.Namespace) -> Any:
    """The run's config: the trial flags make its RunSpec exactly as ``run``'s do (the goal is
    the template every trial's drawn target goes into), the rest is the plan."""
    from labconsole.commands._llm_args import llm_from_args
    from labconsole.commands.run import spec_from_args
    from labconsole.experiments.continual import DEFAULT_TARGETS, EvolveConfig

    llm = llm_from_args(args) if args.policy == "llm" or args.strategist == "llm" else {}
    targets = tuple(float(t) for t in args.targets.split(",")) if args.targets else DEFAULT_TARGETS
    return EvolveConfig.of(spec_from_args(args, llm=llm, camera_events=False), trials=args.trials, first_trial=args.start or 1, lab=args.lab,
                        new_bottle_every=args.new_bottle_every, targets=targets, fixed_target=args.target is not None,
                        vary_sample=not args.fixed_sample, forgetting=not args.no_forgetting, strategist=args.strategist, stream=args.stream)


def handle(args: argparse.Namespace) -> int:
    if args.trials < 1:
        print("labconsole evolve: --trials must be at least 1", file=sys.stderr)
        return 2
    if args.start is not None and args.start < 1:
        print("labconsole evolve: --start must be at least 1 (trials are numbered from 1)", file=sys.stderr)
        return 2
    if args.task == "pour":
        print("labconsole evolve: continual runs cover the pH tasks only (its trial plan draws pH goals); use --task ph or phec", file=sys.stderr)
        return 2
    try:
        cfg = config_from_args(args)
        check_goal_values(cfg)
    except ValueError as exc:
        print(f"labconsole evolve: {exc}", file=sys.stderr)
        return 2
    if (problem := output_problem(args, cfg)) is not None:
        print(f"labconsole evolve: {problem}", file=sys.stderr)
        return 2
    window = effective_window(args.window, cfg.trials)
    if window != args.window:
        print(f"labconsole evolve: --window {args.window} with {cfg.trials} trials would make the first and last windows share trials; "
              f"using windows of {window}", file=sys.stderr)
    from labconsole.commands._checks import check_bank

    check_bank(cfg.memory)
    cassettes = bool(args.llm_record or args.llm_replay)
    if cassettes and cfg.policy != "llm" and cfg.strategist != "llm":
        print("labconsole evolve: --llm-record/--llm-replay need a model to record: --policy llm or --strategist llm", file=sys.stderr)
        return 2
    from labconsole.commands.run import warn_unmet

    warn_unmet(cfg.variants, cfg.task, "evolve")
    if args.seeds or args.cluster != "local":  # several streams, through the executor
        if cassettes:
            print("labconsole evolve: cassettes record one stream; run each seed on its own (without --seeds/--cluster) to record it", file=sys.stderr)
            return 2
        from labconsole.commands._evolve_sweep import evolve_seeds

        return evolve_seeds(args, cfg, window, format_curve, functools.partial(plot_curve, force=args.force))
    return run_stream(args, cfg, window)


def run_stream(args: argparse.Namespace, cfg: EvolveConfig, window: int) -> int:
    """One continual stream in this process: resumed from its bank, recorded or replayed from a
    cassette, its curve printed (a table, or JSON)."""
    from labconsole.experiments.continual import run_evolution

    if cfg.memory is None and cfg.method == "labevolver":
        print("labconsole evolve: no --memory given: the experience bank lives in memory for this run only", file=sys.stderr)
    resume = resume_from_bank(cfg, start_given=args.start is not None)
    if resume.refusal:
        print(f"labconsole evolve: {resume.refusal}", file=sys.stderr)
        return 2
    if resume.trials == 0:
        print(f"labconsole evolve: the bank {cfg.memory} holds all {cfg.trials} trials of this run already; nothing was run "
              f"(give --start {resume.first_trial} and --trials N to add trials, or another --memory to start again)", file=sys.stderr)
        return 0
    cfg = replace(cfg, first_trial=resume.first_trial, trials=resume.trials)
    from agents.policies.cassette import CassetteError
    from labconsole.commands._llm_args import close_cassette, open_cassette

    try:
        cassette = open_cassette(args)
    except (ValueError, CassetteError) as exc:
        print(f"labconsole evolve: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    try:
        with ProgressBar(cfg.trials, "evolve", disabled=args.quiet) as bar, _sigterm_interrupts():
            run = run_evolution(cfg, on_trial=curve_progress(bar), resumed=resume.resumed,
                                cassette=cassette.track("stream") if cassette is not None else None)
    except CassetteError as exc:  # a replay that met a request the cassette does not hold
        print(f"labconsole evolve: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        mark_interrupted(cfg)
        raise
    if close_cassette(cassette, "labconsole evolve"):
        return 1
    out = run.to_dict(window=window)
    if resume.resumed:
        out["resumed_after"] = resume.first_trial - 1
    if args.plot:
        out["plot"] = plot_curve(run, args.plot, force=args.force)
    if args.json:
        print(json.dumps(out, indent=2, default=str))
    else:
        print(format_curve(out))
    return 0


def resume_from_bank(cfg: EvolveConfig, *, start_given: bool) -> Any:
    """Where this run goes on, by what its bank holds of it (``labconsole.experiments.resume``);
    marks the rows of trials a killed run left unfinished, and says so."""
    from labconsole.experiments.resume import Resume, mark_unfinished, resume_point, run_in_bank
    from memory import ExperienceBank

    if cfg.memory is None or cfg.memory == ":memory:" or not os.path.exists(cfg.memory):
        return Resume(cfg.first_trial, cfg.trials)
    with ExperienceBank(cfg.memory, max_records=cfg.max_records) as bank:
        resume = resume_point(run_in_bank(bank, cfg), cfg, start_given=start_given)
        if resume.refusal is None and (marked := mark_unfinished(bank, resume.unfinished)):
            print(f"labconsole evolve: {marked} trial{'s' if marked > 1 else ''} of this run that never ended (the process was killed) "
                  f"marked interrupted in {cfg.memory}", file=sys.stderr)
    if resume.resumed and resume.trials:
        print(f"labconsole evolve: {cfg.memory} holds trials {resume.finished[0]}-{resume.finished[-1]} of this run; going on at trial "
              f"{resume.first_trial} ({resume.trials} left; --start N chooses the first trial)", file=sys.stderr)
    return resume


def mark_interrupted(cfg: EvolveConfig) -> None:
    """After Ctrl-C or SIGTERM (the run closed its bank on the way out): the row of the trial it
    ended in is marked interrupted at once, not left with success NULL for the next run to find."""
    from labconsole.experiments.resume import mark_unfinished, run_in_bank
    from memory import ExperienceBank

    if cfg.memory is None or cfg.memory == ":memory:" or not os.path.exists(cfg.memory):
        return
    try:
        with ExperienceBank(cfg.memory, max_records=cfg.max_records) as bank:
            if mark_unfinished(bank, run_in_bank(bank, cfg).unfinished):
                print(f"labconsole evolve: the trial under way is marked interrupted in {cfg.memory}; run the same command again to go on",
                      file=sys.stderr)
    except Exception as exc:  # noqa: BLE001 (the interrupt is what ends the command; the next run marks the row)
        print(f"labconsole evolve: could not mark the trial under way interrupted ({type(exc).__name__}); the next run will", file=sys.stderr)


@contextlib.contextmanager
def _sigterm_interrupts() -> Any:
    """SIGTERM ends the run as Ctrl-C does (the bank closed, the trial under way marked
    interrupted), not in the middle of a write."""
    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def effective_window(window: int, trials: int) -> int:
    """The first/last window size: at most half the trials, so the windows never overlap."""
    return max(1, min(window, trials // 2 if trials >= 2 else 1))


PLOT_SUFFIXES = (".png", ".svg", ".pdf")


def plot_problem(path: str) -> str | None:
    """Why ``--plot path`` cannot be written (before any trial runs), or None."""
    from pathlib import Path

    p = Path(path)
    if p.suffix.lower() not in PLOT_SUFFIXES:
        return f"give a file name ending in {', '.join(PLOT_SUFFIXES)} (the plot is drawn with matplotlib)"
    if not p.parent.is_dir():
        return f"folder {p.parent} does not exist"
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return "matplotlib is not installed (pip install matplotlib)"
    return None


def output_problem(args: argparse.Namespace, cfg: EvolveConfig) -> str | None:
    """Why ``--plot`` or ``--stream`` cannot be written (before any trial runs), or None."""
    from labconsole.outputs import OutputError, check_append, check_output

    inputs = [cfg.memory, getattr(args, "sweep_db", None)]
    try:
        if args.plot:
            if (problem := plot_problem(args.plot)) is not None:
                return f"--plot {args.plot}: {problem}"
            check_output(args.plot, inputs=[*inputs, cfg.stream], force=args.force)
        if cfg.stream:
            check_append(cfg.stream, inputs=[*inputs, args.plot])
    except OutputError as exc:
        return str(exc)
    return None


def check_goal_values(cfg: EvolveConfig) -> None:
    """Every goal the run can draw (the fixed target, or each of ``targets``), checked like
    ``run`` checks its goal (GoalError)."""
    from labconsole.commands._checks import check_goal

    for target in [cfg.target] if cfg.target is not None else list(cfg.targets):
        check_goal(replace(cfg.goal, target_ph=target))


def format_curve(out: dict[str, Any]) -> str:
    lines = [f"lab: {out['lab']}   method: {out['config']['method']}   trials: {len(out['curve'])}   seed: {out['config']['seed']}"]
    lines.append("  ".join(h.rjust(max(len(h), 4)) for h in HEADERS))
    for row in out["curve"]:
        cells = []
        for (key, fmt), head in zip(COLUMNS, HEADERS):
            value = row.get(key)
            cells.append("-".rjust(max(len(head), 4)) if value is None else fmt.format(value).rjust(max(len(head), 4)))
        line = "  ".join(cells)
        if row.get("drift"):
            line += "   drift: " + "; ".join(row["drift"])
        if row.get("stale_noted"):
            line += "   (noted stale experience)"
        lines.append(line)
    s = out["summary"]
    lines.append("")
    for name in ("first", "last"):
        m = s[name]
        err = m.get("first_dose_abs_error_ph")
        lines.append(f"{name} {m['trials']:>3}: success {m['success_rate']:.2f}  additions {m['additions']:.2f}  pours {m['pours']:.2f}  gate {m['gate_intercepts']:.2f}  "
                     f"lab time {m['lab_time_s']:.0f} s  |first dose error| {'-' if err is None else f'{err:.2f}'} pH  memory {m['memory_size']}")
    lines.append(f"wall time {out['wall_s']:.0f} s ({s['wall_s_per_trial']:.1f} s a trial); extracted {s['extracted_total']} records, bank holds {s['memory_size']}")
    if "plot" in out:
        lines.append(f"plot: {out['plot']}")
    return "\n".join(lines)


def plot_curve(run: Any, path: str, force: bool = False) -> str:
    """Additions, lab time and memory size per trial, drawn with matplotlib into ``path``
    (written whole, then renamed; an existing file replaced only with ``force``)."""
    import matplotlib

    from labconsole.outputs import write_output

    matplotlib.use("Agg")
    import matplotlib.pyplot as mpl

    xs = [r.trial for r in run.rows]
    adds = [r.additions for r in run.rows]
    mem = [r.memory_size for r in run.rows]
    lab_min = [r.lab_time_s / 60.0 for r in run.rows]
    fig, ax = mpl.subplots(3, 1, sharex=True, figsize=(7, 6))
    for a, ys, label in zip(ax, (adds, lab_min, mem), ("additions", "lab time (min)", "memory size")):
        a.plot(xs, ys, marker=".")
        a.set_ylabel(label)
    ax[0].set_title(f"{run.config.method} on {run.lab_name}, seed {run.config.seed}")
    ax[-1].set_xlabel("trial")
    fig.tight_layout()
    try:
        write_output(path, fig.savefig, inputs=[run.config.memory, run.config.stream], force=force)
    finally:
        mpl.close(fig)
    return path
