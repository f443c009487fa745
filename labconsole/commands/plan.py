"""``labconsole plan``: a trial's plan before anything moves (labware, reagents, steps, lab time)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from labconsole.commands._errors import EXIT_USAGE


def register(subparsers: Any) -> None:
    from labconsole.commands.run import add_trial_arguments

    p = subparsers.add_parser("plan", help="what a trial would do, before anything moves: bench, steps, estimated lab time",
                              description="Print the plan of a trial without running it: the bench's labware and reagents from its "
                                          "inventory sheet, the steps the offline planner takes from the goal and the sheet alone (its "
                                          "one-shot plan, with the skills' declared lab times), what happens after the first pass, and "
                                          "what this bank's past trials of the same task and method took. Nothing moves and nothing is "
                                          "written. Takes the same trial flags as `labconsole run`.")
    add_trial_arguments(p)
    p.add_argument("--json", action="store_true", help="print the plan as one JSON object")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    from labconsole.commands.run import goal_from_args
    from labconsole.trial_plan import bench_inventory, plan_trial

    try:
        goal = goal_from_args(args)
    except ValueError as exc:
        print(f"labconsole plan: {exc}", file=sys.stderr)
        return EXIT_USAGE
    bank = _bank(args.memory)
    try:
        plan = plan_trial(goal, args.method, bench_inventory(goal, args.lab_id, args.profile_seed, tuple(args.variant)), max_steps=args.max_steps, bank=bank)
    finally:
        if bank is not None:
            bank.close()
    print(json.dumps(plan.to_dict(), indent=2) if args.json else "\n".join(plan.lines()))
    return 0


def _bank(memory: str | None) -> Any:
    """The bank to read past trials from, read-only; None without one (nothing is created)."""
    from pathlib import Path

    if not memory or not Path(memory).is_file():
        return None
    from memory import BankError, ExperienceBank

    try:
        return ExperienceBank(memory, read_only=True)
    except BankError as exc:  # held by a console or a run: the plan goes without its past trials
        print(f"labconsole plan: past trials not read ({exc})", file=sys.stderr)
        return None
