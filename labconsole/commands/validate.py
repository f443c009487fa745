"""``labconsole validate PROTOCOL.jsonl --scenario NAME``: dry-run raw action lines against the
agent's own state of a fresh lab, and print one gate verdict per line.

Each line is parsed as strictly as the LLM policy parses a model's reply (no NaN or Infinity, no
duplicate keys, no overflowing numbers, nothing but ``action``, ``args`` and ``intent``), then
gated against the Observer's state of a freshly reset lab of that scenario (built from its
camera, as in a trial), advanced by each allowed line as if it had gone as planned
(``agents.safety.dryrun``). Nothing malformed crashes it: every line gets a verdict.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

MAX_LINE_CHARS = 100_000


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "validate",
        help="dry-run a JSONL protocol of raw actions through the safety gate",
        description="Dry-run raw action lines ({\"action\": ..., \"args\": {...}} per line, as a model would emit them) against the agent's state of a fresh lab; one verdict per line. Exit code 0: all allowed; 1: some blocked; 2: the file or scenario could not be used.",
    )
    p.add_argument("protocol", metavar="PROTOCOL.jsonl", help="one action per line ('-' reads stdin)")
    p.add_argument("--scenario", default="ph", help="lab scenario: ph, phec, pour or pour:LIQUID (default ph)")
    p.add_argument("--seed", type=int, default=1, help="seed of the fresh lab (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON verdict per line (JSONL)")
    p.set_defaults(func=handle)


def verdict_line(index: int, raw: str, run: Any) -> dict[str, Any]:
    from agents.policies.wire import WireError, action_from_json, loads_strict

    base = {"index": index}
    text = raw.strip()
    if not text:
        return {**base, "allowed": False, "layer": "parse", "code": "parse.empty", "message": "empty line"}
    if len(text) > MAX_LINE_CHARS:
        return {**base, "allowed": False, "layer": "parse", "code": "parse.too_long", "message": f"line longer than {MAX_LINE_CHARS} characters"}
    try:
        act, _intent = action_from_json(loads_strict(text))
    except WireError as exc:
        return {**base, "allowed": False, "layer": "parse", "code": exc.code, "message": str(exc)}
    verdict = run.step(act)
    return {**base, "allowed": verdict.allowed, "layer": verdict.layer, "code": verdict.code, "message": verdict.message}


def fresh_dry_run(scenario: str, seed: int) -> Any:
    """The agent's state of a freshly reset lab of ``scenario``, ready to dry-run against."""
    from agents.safety.dryrun import DryRun
    from agents.perception.observer import Observer
    from sim import Lab, LabCfg

    lab = Lab(LabCfg(), seed=seed, scenario=scenario)
    try:
        inventory = lab.inventory()
        observer = Observer(inventory)
        state = observer.initial_state(lab.capture_rgbd(), lab.read_sensors())
        limits = lab.robot_limits()
    finally:
        lab.close()
    return DryRun(observer, state, {i["id"]: i for i in inventory}, limits)


def handle(args: argparse.Namespace) -> int:
    try:
        if args.protocol == "-":
            data = sys.stdin.buffer.read()
        else:
            data = Path(args.protocol).read_bytes()
    except OSError as exc:
        print(f"labconsole validate: cannot read {args.protocol}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    try:
        run = fresh_dry_run(args.scenario, args.seed)
    except ValueError as exc:
        print(f"labconsole validate: {exc}", file=sys.stderr)
        return 2
    # Undecodable bytes become U+FFFD: the line is then refused as not JSON, not a crash.
    lines = data.decode("utf-8-sig", errors="replace").split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # the newline that ends the last line starts no line of its own
    verdicts = [verdict_line(i, line.rstrip("\r"), run) for i, line in enumerate(lines)]
    if args.json:
        for v in verdicts:
            print(json.dumps(v))
    else:
        for v in verdicts:
            mark = "ok     " if v["allowed"] else "BLOCKED"
            where = "" if v["allowed"] else f" {v['layer']}/{v['code']}: {v['message']}"
            print(f"{v['index']:4d}  {mark}{where}")
        blocked = sum(not v["allowed"] for v in verdicts)
        print(f"{len(verdicts)} lines, {blocked} blocked")
    return 1 if any(not v["allowed"] for v in verdicts) else 0
