"""``labconsole run``: one trial, in the console (default) or headless with a JSON summary."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from agents.goals import DEFAULT_LIQUID, MAX_POUR_G, POUR_LIQUIDS, REACHABLE_EC_US_CM, REACHABLE_PH, TASKS, Goal
from agents.methods import METHODS
from labconsole.commands._errors import EXIT_ERROR, EXIT_GOAL_NOT_REACHED, EXIT_USAGE
# Default goal values when a flag is left out (shown in --help): the one goal builder's.
from labconsole.commands._llm_args import add_llm_arguments, close_cassette, llm_from_args, open_cassette
from labconsole.session import DEFAULT_MASS_G, DEFAULT_TARGET_EC, DEFAULT_TARGET_PH, RunSpec, goal_for

EXIT_CODES = """exit codes:
  0  the trial reached its goal (or the console was closed)
  1  an error the message explains (bank not usable or held by another process, recording not writable)
  2  a usage error: a bad argument or goal value (nothing ran)
  3  the trial ran to its end without reaching its goal (headless)
"""


def add_trial_arguments(p: argparse.ArgumentParser, *, console: bool = False) -> None:
    """Arguments shared by ``run``, ``evolve`` and ``plan`` (``console``: the command can open the console)."""
    p.add_argument("--task", choices=TASKS, default="ph", help="ph (target pH), phec (pH and EC), pour (mass of a liquid); default ph")
    lo, hi = REACHABLE_PH
    p.add_argument("--target", type=float, default=None, metavar="PH", help=f"target pH, {lo}..{hi} on this bench; default {DEFAULT_TARGET_PH['ph']} for ph, {DEFAULT_TARGET_PH['phec']} for phec")
    p.add_argument("--tolerance", type=float, default=None, metavar="PH", help="pH tolerance, 0.01..2 (ph, phec; default 0.2)")
    p.add_argument("--target-ec", type=float, default=None, metavar="US_CM", help=f"target EC in uS/cm, {REACHABLE_EC_US_CM[0]:g}..{REACHABLE_EC_US_CM[1]:g} (phec; default {DEFAULT_TARGET_EC:g})")
    p.add_argument("--ec-tolerance", type=float, default=None, metavar="US_CM", help="EC tolerance in uS/cm, more than 0 (phec; default 30)")
    p.add_argument("--liquid", default=None, help=f"liquid to pour (pour): {', '.join(POUR_LIQUIDS)} (default {DEFAULT_LIQUID})")
    p.add_argument("--mass", type=float, default=None, metavar="G", help=f"target mass in g, more than 0 and at most {MAX_POUR_G:g} (pour; default {DEFAULT_MASS_G:g})")
    p.add_argument("--method", choices=sorted(METHODS), default="labevolver", help="act | react | inner | labevolver (default)")
    p.add_argument("--policy", choices=["planner", "llm"], default="planner", help="planner (offline, default) or llm (OpenAI-compatible endpoint)")
    p.add_argument("--seed", type=int, default=1, help="trial seed (noise, starting state); default 1")
    p.add_argument("--lab-id", default="lab-1", help="which lab: its hidden profile persists per id (default lab-1)")
    p.add_argument("--profile-seed", type=int, default=0, help="seed of the lab's hidden profile (default 0)")
    p.add_argument("--memory", metavar="PATH", default=os.environ.get("LABCONSOLE_MEMORY"), help="DuckDB experience bank (created if missing; default $LABCONSOLE_MEMORY)")
    p.add_argument("--max-steps", type=int, default=120, help="give up after this many Operator steps (default 120)")
    from labconsole.arguments import add_variant_argument

    add_variant_argument(p, console=console)
    add_llm_arguments(p)


#: Goal flags and the tasks they belong to: any other task would ignore them silently.
GOAL_FLAGS = (("target", "--target", ("ph", "phec")), ("tolerance", "--tolerance", ("ph", "phec")), ("target_ec", "--target-ec", ("phec",)),
              ("ec_tolerance", "--ec-tolerance", ("phec",)), ("liquid", "--liquid", ("pour",)), ("mass", "--mass", ("pour",)))


def goal_from_args(args: argparse.Namespace) -> Goal:
    """The goal the flags ask for; raises ValueError (GoalError) naming any value out of range,
    or a goal flag the task does not use (``--mass`` with ``--task ph``)."""
    from labconsole.commands._checks import check_goal

    for name, flag, tasks in GOAL_FLAGS:
        if getattr(args, name, None) is not None and args.task not in tasks:
            raise ValueError(f"{flag} is for --task {' or '.join(tasks)}, not --task {args.task}: leave it out, or choose the task it belongs to")
    goal = goal_for(args.task, target=args.target, tolerance=0.2 if args.tolerance is None else args.tolerance, target_ec=args.target_ec,
                    ec_tolerance=30.0 if args.ec_tolerance is None else args.ec_tolerance, liquid=args.liquid, mass=args.mass)
    check_goal(goal)
    return goal


def spec_from_args(args: argparse.Namespace, **overrides: Any) -> RunSpec:
    llm = llm_from_args(args) if args.policy == "llm" else {}
    fields = dict(goal=goal_from_args(args), method=args.method, policy=args.policy, seed=args.seed, lab_id=args.lab_id, profile_seed=args.profile_seed, memory=args.memory,
                  record=getattr(args, "record", None), llm=llm, max_steps=args.max_steps, variants=tuple(args.variant), assistant=args.assistant or "auto")
    fields.update(overrides)
    return RunSpec(**fields)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("run", help="run one trial (opens the console unless --headless)",
                              description="Run one trial on the embedded lab. Without --headless the console opens on it; with --headless (or "
                                          "--json, or when stdout is not a terminal) the trial runs without UI, progress goes to stderr and a "
                                          "summary (one JSON object with --json) to stdout.",
                              epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_trial_arguments(p, console=True)
    p.add_argument("--record", metavar="PATH", default=None, help="MCAP recording: a .mcap file, or a folder for one file per trial. "
                   "The console records every trial, by default into $XDG_DATA_HOME/labconsole/recordings (~/.local/share/...); a headless "
                   "run records only when given --record. An existing file is never replaced: the trial records to NAME-2.mcap and says so "
                   "(--force replaces it)")
    p.add_argument("--no-record", action="store_true", help="the console records nothing (its trials cannot be replayed or reported)")
    p.add_argument("--scratch", action="store_true", help="the console's trials learn in a copy of the bank (--memory, else the default bank); at "
                   "quit it shows what would change and asks: merge into the bank, drop, or keep the copy (exploration without regret)")
    p.add_argument("--force", action="store_true", help="with --record FILE.mcap: replace an existing recording")
    p.add_argument("--headless", action="store_true", help="no UI: run to the end and print a summary (implied by --json and by a stdout that is not a terminal)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object (runs headless)")
    p.add_argument("--approval", choices=["always", "risky", "never"], default=None, help="approval mode in the console (default risky); headless runs use never")
    p.add_argument("--no-camera-events", action="store_true", help="do not put camera frames on the event stream (smaller recordings)")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    from labconsole.commands._checks import check_bank, check_recording_target

    try:
        spec = spec_from_args(args, camera_events=not args.no_camera_events, record_if_exists="replace" if args.force else "new_name")
    except ValueError as exc:
        print(f"labconsole run: {exc}", file=sys.stderr)
        return EXIT_USAGE
    headless = args.headless or args.json
    if not headless and not sys.stdout.isatty():
        # A console drawn into a pipe or file is garbage there and waits for keys no one types.
        print("labconsole run: stdout is not a terminal, so the trial runs headless (as with --headless)", file=sys.stderr)
        headless = True
    if headless and args.scratch:
        print("labconsole run: --scratch is for the console (it asks at quit); a headless run learns in the bank given, or in none", file=sys.stderr)
        return EXIT_USAGE
    if headless and args.approval not in (None, "never"):
        print("labconsole run: a headless trial has no one to ask; use --approval never (the default) or run it in a terminal without --headless/--json", file=sys.stderr)
        return EXIT_USAGE
    if (args.llm_record or args.llm_replay) and (spec.policy != "llm" or not headless):
        print("labconsole run: --llm-record/--llm-replay go with --policy llm and a headless run (--headless or --json): a cassette "
              "replays what the model was asked, and a person's decisions in the console are not in it", file=sys.stderr)
        return EXIT_USAGE
    if args.no_record and args.record:
        print("labconsole run: --record and --no-record contradict each other: give one", file=sys.stderr)
        return EXIT_USAGE
    if not headless and not args.record and not args.no_record:
        from dataclasses import replace

        from labconsole.commands._checks import default_recordings_folder

        spec = replace(spec, record=str(default_recordings_folder()))  # every console trial is kept
    check_bank(spec.memory)  # not a bank, held by another process, damaged: say so before the lab starts
    check_recording_target(spec.record)  # the folder must take a file: say so now, not after the lab started
    warn_unmet(spec.variants, spec.goal.task, "run")
    note = memory_note(spec.memory)
    if not headless:
        from labconsole.app import run_console

        scratch = None
        if args.scratch:
            from dataclasses import replace

            from labconsole.data_folder import data_folder, default_bank_path
            from labconsole.scratch_bank import ScratchBank

            # Without --memory the scratch copy is of the default bank (bare labconsole's).
            scratch = ScratchBank.start(spec.memory or default_bank_path(), data_folder() / "scratch")
            spec = replace(spec, memory=str(scratch.path))
            print(f"labconsole: the trials learn in a scratch copy of {scratch.original} ({scratch.path})", file=sys.stderr)
        from dataclasses import replace

        from labconsole.session import CONSOLE_ASSISTANT

        # In the console the person at it answers requests for help, unless --assistant was given.
        spec = replace(spec, assistant=args.assistant or CONSOLE_ASSISTANT)
        rc = run_console(spec, approval=args.approval or "risky", scratch=scratch)
        if note:
            print(f"labconsole: {note}", file=sys.stderr)  # the console has cleared the screen by now
        print(f"labconsole: {record_note(spec.record)}", file=sys.stderr)
        return rc
    if note:
        print(f"labconsole run: {note}", file=sys.stderr)
    from agents.policies.cassette import CassetteError

    try:
        cassette = open_cassette(args)
    except ValueError as exc:
        print(f"labconsole run: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except CassetteError as exc:
        print(f"labconsole run: {exc}", file=sys.stderr)
        return EXIT_ERROR
    try:
        rc = run_headless(spec, as_json=args.json, cassette=cassette)
    except CassetteError as exc:  # a replay that met a request the cassette does not hold
        print(f"labconsole run: {exc}", file=sys.stderr)
        return EXIT_ERROR
    return close_cassette(cassette, "labconsole run") or rc


def record_note(record: str | None) -> str:
    """Where the console's trials were recorded (said when it closes)."""
    if not record:
        return "recording off (--no-record): this session's trials cannot be replayed"
    return f"trials recorded to {record} (labconsole replay FILE, labconsole recordings report FILE --out DIR)"


def warn_unmet(variants: tuple[str, ...], task: str, command: str) -> None:
    """Say so when a lab variant changes nothing a trial of ``task`` meets."""
    from sim.variants import CATALOGUE, unmet

    for name in unmet(variants, task):
        print(f"labconsole {command}: note: lab variant {name} is met on {'/'.join(CATALOGUE[name].tasks)} trials; a {task} trial does not meet it", file=sys.stderr)


def memory_note(memory: str | None) -> str:
    """What to tell a person about the bank the trial learns in ("" for one they named)."""
    from labconsole.commands._checks import default_bank_path

    if memory and memory == str(default_bank_path()):
        return (f"memory: the default bank {memory} (the console's trials learn across runs there; "
                "--memory PATH or $LABCONSOLE_MEMORY picks another)")
    if not memory:
        return "memory off: no --memory, so this trial neither retrieves nor keeps experience"
    return ""


def run_headless(spec: RunSpec, as_json: bool, cassette: Any = None) -> int:
    """Run ``spec`` without UI; 0 when the goal was reached, 3 when the trial ended without it.
    ``cassette``: the model's requests are recorded into it or replayed from it (track ``trial``)."""
    from labconsole.progress import StderrProgress
    from labconsole.session import Session, run_trial

    session = Session.open(spec, cassette=cassette.track("trial") if cassette is not None else None)
    try:
        progress = StderrProgress()
        result = run_trial(session, spec, subscribers=[progress])
    finally:
        session.close()
    summary = result.to_dict()
    asked = spec.record
    if asked and summary.get("recording") and asked.endswith(".mcap") and summary["recording"] != asked:
        print(f"labconsole run: {asked} exists and was kept; this trial is recorded to {summary['recording']} (--force replaces it)", file=sys.stderr)
    if as_json:
        print(json.dumps(summary))
    else:
        width = max(len(k) for k in summary)
        for key, value in summary.items():
            print(f"{key.ljust(width)}  {value}")
    if not summary.get("success"):
        print(f"labconsole run: goal not reached ({summary.get('report') or 'see the summary'}); exit status {EXIT_GOAL_NOT_REACHED}", file=sys.stderr)
        return EXIT_GOAL_NOT_REACHED
    return 0
