"""``labconsole recordings info|recover|export-rerun|check``: inspect and repair trial recordings."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from labconsole.commands._errors import recording_errors, usage


def register(subparsers: Any) -> None:
    """Add the ``recordings`` command and its sub-commands (CLI plug-in, docs/contracts.md)."""
    parser = subparsers.add_parser(
        "recordings", help="inspect, validate, repair and export MCAP trial recordings",
        description="Inspect, validate, repair and export MCAP trial recordings (docs/recordings.md).")
    parser.set_defaults(func=lambda args: usage(parser))
    sub = parser.add_subparsers(dest="recordings_command", metavar="COMMAND")

    info = sub.add_parser("info", help="topics, counts, time ranges, trial and metadata")
    info.add_argument("file", metavar="FILE")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=_info)

    recover = sub.add_parser("recover", help="rewrite every complete record of a damaged "
                                             "recording into a valid indexed MCAP")
    recover.add_argument("file", metavar="FILE")
    recover.add_argument("-o", "--output", required=True, metavar="OUT")
    recover.add_argument("--json", action="store_true", help="print the report as JSON")
    recover.set_defaults(func=_recover)

    export = sub.add_parser("export-rerun", help="convert a recording to a Rerun .rrd file")
    export.add_argument("file", metavar="FILE.mcap")
    export.add_argument("-o", "--output", required=True, metavar="FILE.rrd")
    export.set_defaults(func=_export)

    check = sub.add_parser("check", help="validate structure, CRCs, schemas, seq and images "
                                         "(and run `rerun mcap check`)")
    check.add_argument("file", metavar="FILE")
    check.add_argument("--no-rerun", action="store_true", help="skip the rerun CLI check")
    check.add_argument("--json", action="store_true")
    check.set_defaults(func=_check)


@recording_errors
def _info(args: argparse.Namespace) -> int:
    from recordings import recording_info

    info = recording_info(args.file)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(_format_info(info))
    return 0


def _format_info(info: dict[str, Any]) -> str:
    def span(key: str, unit: str = "") -> str:
        value = info.get(key)
        return "-" if not value else f"{value[0]:g}..{value[1]:g}{unit}"

    lines = [
        f"file        {info['path']} ({info['bytes']} bytes, "
        f"{'complete' if info['complete'] else 'NOT CLOSED: recover it'})",
        f"trial       {info['trial_id']}   lab profile {info['lab_profile_id']}",
        f"events      {info['events']} (seq {span('seq')}, steps {span('steps')})",
        f"lab time    {span('t_lab', ' s')}",
        f"wall time   {span('t_wall', ' s (Unix)')}",
        "topics",
    ]
    for topic, t in sorted(info["topics"].items()):
        lines.append(f"  {topic:<22} {t['messages']:>7}  {t['schema']}")
    if info["attachments"]:
        lines.append("attachments")
        for name, a in info["attachments"].items():
            lines.append(f"  {name:<22} {a['bytes']:>7} B  {a['media_type']}")
    meta = info["metadata"].get("labevolver.recording", {})
    if meta:
        lines.append("metadata")
        lines += [f"  {k:<22} {v}" for k, v in sorted(meta.items())]
    for problem in info["chunks_skipped"]:
        lines.append(f"damaged     {problem}")
    return "\n".join(lines)


@recording_errors
def _recover(args: argparse.Namespace) -> int:
    from recordings import recover

    report = recover(args.file, args.output)
    if args.json:
        from dataclasses import asdict

        print(json.dumps(asdict(report), indent=2))
    else:
        print(report.summary())
    return 0


@recording_errors
def _export(args: argparse.Namespace) -> int:
    from recordings.rerun_export import export_rerun

    export_rerun(args.file, args.output)
    print(f"wrote {args.output}; open it with `rerun {args.output}`")
    return 0


@recording_errors
def _check(args: argparse.Namespace) -> int:
    from recordings.check import check

    report = check(args.file, use_rerun=not args.no_rerun)
    if args.json:
        print(json.dumps({"ok": report.ok, "problems": report.problems, "notes": report.notes,
                          "events": report.events, "frames_decoded": report.frames_decoded},
                         indent=2))
    else:
        status = "OK" if report.ok else f"{len(report.problems)} PROBLEM(S)"
        print(f"{args.file}: {status} ({report.events} events, "
              f"{report.frames_decoded} JPEG frames decoded)")
        for problem in report.problems:
            print(f"  problem: {problem}")
        for note in report.notes:
            print(f"  note:    {note}")
    return 0 if report.ok else 1
