"""``labconsole recordings info|recover|export-rerun|check``: inspect and repair trial recordings."""

from __future__ import annotations

import argparse
import json
from typing import Any

from labconsole.commands._errors import recording_errors, usage


def register(subparsers: Any) -> None:
    """Add the ``recordings`` command and its sub-commands (CLI plug-in, docs/contracts.md)."""
    parser = subparsers.add_parser(
        "recordings", help="inspect, validate, repair and export MCAP trial recordings",
        description="Inspect, validate, repair and export MCAP trial recordings (docs/recordings.md).")
    parser.set_defaults(func=lambda args: usage(parser))
    sub = parser.add_subparsers(dest="recordings_command", metavar="COMMAND")
    raw = argparse.RawDescriptionHelpFormatter

    info = sub.add_parser("info", help="topics, counts, time ranges, trial and metadata", formatter_class=raw,
                          description="Summarise a recording by streaming it once: whether it was closed normally, its trial "
                                      "and lab profile, how many events (seq and step ranges), lab time and wall-clock dates, "
                                      "topics with message counts, attachments and metadata. Works on a file cut short by a crash.")
    info.add_argument("file", metavar="FILE", help="an .mcap recording (from labconsole run --record)")
    info.add_argument("--json", action="store_true", help="print the summary as JSON (times as Unix seconds)")
    info.set_defaults(func=_info)

    recover = sub.add_parser("recover", help="rewrite every complete record of a damaged recording into a valid indexed MCAP",
                             formatter_class=raw,
                             description="Copy every complete, CRC-valid record of FILE into a new, indexed MCAP file OUT that any "
                                         "reader, Foxglove and Rerun open. Damage inside the file (a flipped bit in a record "
                                         "length, a garbled or CRC-failing chunk) is skipped by resynchronising on the next valid "
                                         "record, and reported.",
                             epilog="exit codes:\n  0  recovered; the source was intact or only cut short at its end (a crash)\n"
                                    "  1  recovered, but damage inside the source was skipped or repaired (events may be lost: see "
                                    "the WARNING), or nothing could be recovered (no output is written)")
    recover.add_argument("file", metavar="FILE", help="the damaged or unclosed .mcap recording")
    recover.add_argument("-o", "--output", required=True, metavar="OUT", help="the new .mcap file (must not exist unless --force; never FILE, never through a symlink)")
    recover.add_argument("--force", action="store_true", help="replace OUT if it exists (written whole, then renamed into place)")
    recover.add_argument("--json", action="store_true", help="print the report as JSON")
    recover.set_defaults(func=_recover)

    export = sub.add_parser("export-rerun", help="convert a recording to a Rerun .rrd file",
                            description="Convert a recording to a Rerun .rrd file: camera frames, depth, sensor series and the "
                                        "event log on the recording's lab-time timeline. Open it with `rerun FILE.rrd`.")
    export.add_argument("file", metavar="FILE.mcap", help="the recording to convert")
    export.add_argument("-o", "--output", required=True, metavar="FILE.rrd", help="the .rrd file to write (its folder must exist; "
                        "an existing file is kept unless --force; never the input, never through a symlink)")
    export.add_argument("--force", action="store_true", help="replace FILE.rrd if it exists (written whole, then renamed into place)")
    export.set_defaults(func=_export)

    check = sub.add_parser("check", help="validate structure, CRCs, schemas, seq and images (and run `rerun mcap check`)",
                           description="Validate a recording independently of the reader: MCAP structure and summary, chunk and "
                                       "data CRCs, every message against its JSON schema, seq without gaps, JPEG frames decode; "
                                       "also runs `rerun mcap check` when the rerun CLI is installed. Exit 0: OK; 1: problems found.")
    check.add_argument("file", metavar="FILE", help="the .mcap recording to check")
    check.add_argument("--no-rerun", action="store_true", help="skip the rerun CLI check")
    check.add_argument("--json", action="store_true", help="print the report as JSON")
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


def _shown(line: str) -> str:
    from recordings.text import printable

    return printable(line, limit=10_000)


def _format_info(info: dict[str, Any]) -> str:
    def span(key: str, unit: str = "") -> str:
        value = info.get(key)
        return "-" if not value else f"{value[0]:g}..{value[1]:g}{unit}"

    lines = [
        f"file        {info['path']} ({info['bytes']} bytes, {_closed_state(info)})",
        f"trial       {info['trial_id']}   lab profile {info['lab_profile_id']}",
        f"events      {info['events']} (seq {span('seq')}, steps {span('steps')})",
        f"lab time    {span('t_lab', ' s')}",
        f"wall time   {_dates(info.get('t_wall'))}",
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
    for problem in info.get("resyncs", []):
        lines.append(f"damaged     {problem}")
    # Names, metadata and ids are the file's: escape control characters before the terminal sees them.
    return "\n".join(_shown(line) for line in lines)


def _closed_state(info: dict[str, Any]) -> str:
    """Closed normally, all events but no index (writer stopped before closing), or cut short."""
    if info["complete"]:
        return "complete, closed normally"
    if info.get("ended"):
        return ("all events through trial.end, but not closed: no index, so some readers refuse it; "
                "`labconsole recordings recover FILE -o NEW.mcap` adds one")
    return "NOT CLOSED, cut short before trial.end: `labconsole recordings recover FILE -o NEW.mcap` keeps every complete event"


def _dates(span: list[float] | None) -> str:
    """A wall-clock range as UTC dates: ``2026-12-16 18:30:05.1 .. 18:30:13.4 UTC (8.3 s)``."""
    if not span:
        return "-"
    from datetime import datetime, timezone

    a, b = (datetime.fromtimestamp(t, tz=timezone.utc) for t in span)
    end = b.strftime("%H:%M:%S.%f")[:-5] if a.date() == b.date() else b.strftime("%Y-%m-%d %H:%M:%S.%f")[:-5]
    return f"{a.strftime('%Y-%m-%d %H:%M:%S.%f')[:-5]} .. {end} UTC ({span[1] - span[0]:.1f} s)"


@recording_errors
def _recover(args: argparse.Namespace) -> int:
    from recordings import recover
    from recordings.scan import open_recording

    from labconsole.outputs import atomic_output

    open_recording(args.file).close()  # not a recording: say so before any output is considered
    with atomic_output(args.output, inputs=[args.file], force=args.force) as staged:
        report = recover(args.file, staged)
    report.output = args.output
    if args.json:
        from dataclasses import asdict

        print(json.dumps({**asdict(report), "missing_seqs": report.missing_seqs[:1000], "events_lost": report.events_lost,
                          "damaged_inside": report.damaged_inside}, indent=2))
    else:
        print(report.summary())
    return 1 if report.damaged_inside else 0


@recording_errors
def _export(args: argparse.Namespace) -> int:
    from recordings.rerun_export import export_rerun
    from recordings.scan import open_recording

    from labconsole.outputs import atomic_output

    open_recording(args.file).close()
    # Written whole in a private folder, then renamed: a failed export leaves no partial file.
    with atomic_output(args.output, inputs=[args.file], force=args.force) as staged:
        export_rerun(args.file, staged)
    print(_shown(f"wrote {args.output}; open it with `rerun {args.output}`"))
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
            print(_shown(f"  problem: {problem}"))
        for note in report.notes:
            print(_shown(f"  note:    {note}"))
    return 0 if report.ok else 1
