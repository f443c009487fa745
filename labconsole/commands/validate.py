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
from typing import Any

from labconsole.dry_run import fresh_dry_run, verdict_line

#: A protocol is read at most this far (``validate /dev/zero`` must end, not fill the memory).
MAX_FILE_BYTES = 16 * 1024 * 1024
LAYER_NAMES = {"interface": "the interface check", "procedural": "the procedural check", "physical": "the physical check", "parse": "the parser"}


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "validate",
        help="dry-run a JSONL protocol of raw actions through the safety gate",
        description="Dry-run raw action lines ({\"action\": ..., \"args\": {...}} per line, as a model would emit them) against the agent's state of a fresh lab; one verdict per line, numbered from 1, with what to do about a blocked one. --json prints one JSON object per line instead (\"index\" counts from 0). Exit code 0: all allowed; 1: some blocked; 2: the file or scenario could not be used.",
    )
    p.add_argument("protocol", metavar="PROTOCOL.jsonl", help="one action per line ('-' reads stdin)")
    p.add_argument("--scenario", default="ph", help="lab scenario: ph, phec, pour or pour:LIQUID (default ph)")
    p.add_argument("--seed", type=int, default=1, help="seed of the fresh lab (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON verdict per line (JSONL)")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    try:
        if args.protocol == "-":
            data = sys.stdin.buffer.read(MAX_FILE_BYTES + 1)
        else:
            with open(args.protocol, "rb") as f:
                data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        print(f"labconsole validate: cannot read {args.protocol}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    if len(data) > MAX_FILE_BYTES:
        print(f"labconsole validate: {args.protocol} is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB; a protocol is one JSON action per line "
              "(is this the right file?)", file=sys.stderr)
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
            print(json.dumps({k: v[k] for k in ("index", "allowed", "layer", "code", "message")}))
    else:
        print("\n".join(describe(verdicts, lines)))
    return 1 if any(not v["allowed"] for v in verdicts) else 0


def describe(verdicts: list[dict[str, Any]], lines: list[str]) -> list[str]:
    """The verdicts for a person: line numbers from 1, what the line does, why it would be
    blocked and what to do instead, and a closing sentence."""
    out = []
    for v, raw in zip(verdicts, lines):
        n = v["index"] + 1
        what = _what(raw)
        if v["allowed"]:
            out.append(f"line {n:>3}: ok       {what}")
            continue
        who = LAYER_NAMES.get(str(v["layer"]), f"the {v['layer']} check")
        out.append(f"line {n:>3}: BLOCKED  {what}")
        out.append(f"          {who} refused it ({v['code']}): {v['message']}")
        if v.get("remedy"):
            out.append(f"          what to do: {v['remedy']}")
    blocked = [v["index"] + 1 for v in verdicts if not v["allowed"]]
    total = len(verdicts)
    if not total:
        out.append("the protocol is empty: nothing to check (one JSON action per line)")
    elif not blocked:
        out.append(f"all {total} lines would pass the safety gate")
    else:
        which = ", ".join(map(str, blocked[:10])) + (" ..." if len(blocked) > 10 else "")
        out.append(f"{len(blocked)} of {total} lines would be blocked (line{'s' if len(blocked) > 1 else ''} {which}); "
                   "the lines after a blocked one are checked as if it had been skipped")
    return out


def _what(raw: str) -> str:
    """``pour tube_acid -> beaker 3.0 g``-like: the action name and its arguments, short."""
    try:
        obj = json.loads(raw)
        args = obj.get("args") or {}
        text = f"{obj.get('action', '?')} " + " ".join(f"{k}={json.dumps(v)}" for k, v in args.items())
    except Exception:  # noqa: BLE001 - a malformed line is shown as it is
        text = raw.strip()
    return text if len(text) <= 70 else text[:67] + "..."
