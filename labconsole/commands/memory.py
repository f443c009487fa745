"""``labconsole memory stats|show|history|rollback --memory PATH``: inspect and repair a bank."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from labconsole.commands._errors import bank_errors, usage
from labconsole.commands.sql import add_memory_argument, memory_path, open_for_reading, shown, write_rows


def register(subparsers: Any) -> None:
    """Add the ``memory`` command and its sub-commands (CLI plug-in, docs/contracts.md)."""
    parser = subparsers.add_parser(
        "memory", help="experience bank: stats, show a record, its history, roll back a change",
        description="Inspect the experience bank and roll back changes (docs/memory.md).")
    parser.set_defaults(func=lambda args: usage(parser))
    sub = parser.add_subparsers(dest="memory_command", metavar="COMMAND")

    stats = sub.add_parser("stats", help="how many records, events, trials; scores",
                           description="Counts of the bank: experience records by kind, change events, trials, retrievals, "
                                       "and the score range. Opens the bank read-only (a copy while another process writes it).")
    show = sub.add_parser("show", help="one experience, with where it came from",
                          description="One experience record: kind, condition, payload, text, score and counters, and the "
                                      "trial, recording and step range it was extracted from.")
    show.add_argument("id", metavar="ID", help="experience id (exp-...), e.g. from `labconsole sql \"SELECT id, text FROM experiences\"`")
    history = sub.add_parser("history", help="every change to one experience, oldest first",
                             description="Every change to one experience (ADD, UPDATE, UPVOTE, DOWNVOTE, DECAY, DELETE, ROLLBACK), "
                                         "oldest first, with its event id, score after it, tick, trial, step and reason.")
    history.add_argument("id", metavar="ID", help="experience id (exp-...)")
    rollback = sub.add_parser("rollback", help="restore a record to its state before an event",
                              description="Restore one experience to its state just before EVENT_ID (from `memory history`); the "
                                          "rollback is itself recorded as an event. Opens the bank for writing: no other process "
                                          "may hold it.")
    rollback.add_argument("event_id", metavar="EVENT_ID", type=int, help="event id from `memory history`")
    for p, fn in ((stats, _stats), (show, _show), (history, _history), (rollback, _rollback)):
        add_memory_argument(p)
        p.add_argument("--json", action="store_true", help="print JSON")
        p.set_defaults(func=bank_errors(fn))


def _print_json(value: Any) -> None:
    json.dump(value, sys.stdout, indent=1, default=str)
    sys.stdout.write("\n")


def _stats(args: argparse.Namespace) -> int:
    with open_for_reading(memory_path(args)) as bank:
        stats = bank.stats()
    if args.json:
        _print_json(stats)
        return 0
    for key, value in stats.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k} {v}" for k, v in value.items()) or "-"
        elif isinstance(value, float):
            value = f"{value:.3f}"
        print(f"{key:15} {shown(value)}")
    return 0


def _show(args: argparse.Namespace) -> int:
    with open_for_reading(memory_path(args)) as bank:
        exp = bank.get(args.id)
        _, trial = bank.sql("SELECT recording, method, seed, lab_id FROM trials WHERE trial_id = ?", [exp.trial_id])
    record = exp.to_dict()
    if trial:
        record["recording"], record["method"], record["seed"], record["lab_id"] = trial[0]
    if args.json:
        _print_json(record)
        return 0
    for key, value in record.items():
        if isinstance(value, dict):
            value = json.dumps(value, sort_keys=True)
        print(f"{key:17} {shown(value)}")  # text from the file: no raw control characters
    if exp.trial_id is not None:
        print(shown(f"{'recording stretch':17} trial {exp.trial_id}, steps {exp.step_first}..{exp.step_last}"))
    return 0


def _history(args: argparse.Namespace) -> int:
    with open_for_reading(memory_path(args)) as bank:
        events = bank.history(args.id)
    if not events:
        from memory import BankError

        raise BankError(f"no events for {args.id!r}; check the id (labconsole sql \"SELECT id, text FROM experiences\")")
    if args.json:
        _print_json(events)
        return 0
    cols = ["event_id", "op", "delta", "score_after", "tick", "trial_id", "step", "reason"]
    write_rows(cols, [[e[c] for c in cols] for e in events], "table", sys.stdout)
    return 0


def _rollback(args: argparse.Namespace) -> int:
    from memory import BankError, ExperienceBank

    path = memory_path(args)
    try:
        bank = ExperienceBank(path, read_only=False) if _exists(path) else None
    except BankError as exc:
        raise BankError(f"{exc}\nA rollback writes: stop the console that holds the bank, or roll back from it") from exc
    if bank is None:
        raise BankError(f"no experience bank at {path}: check the --memory path")
    try:
        change = bank.rollback(args.event_id)
    finally:
        bank.close()
    if args.json:
        _print_json(change.to_dict())
    else:
        print(f"event {change.event_id}: ROLLBACK of {args.event_id} on {change.experience_id} "
              f"(score now {change.score_after if change.score_after is not None else 'deleted'})")
    return 0


def _exists(path: str) -> bool:
    from pathlib import Path

    return Path(path).exists()
