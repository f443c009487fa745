"""Validate a recording: structure, checksums, schemas, seq continuity, images; and Rerun's opinion.

``check`` does not trust the writer: it re-reads the bytes with our own framing scanner, checks
every chunk CRC and the data-section CRC, validates each message against the JSON schema stored
*in the file*, decodes every JPEG with OpenCV, and (when the ``rerun`` CLI is installed, as it is
with rerun-sdk) asks Rerun's independent Rust MCAP implementation (``rerun mcap check``).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Channel, Message, Schema

from .decode import check_event, decode_body, validate
from .errors import RecordingError
from .rerun_reader import memory_bound, rerun_cli, run_bounded
from .scan import ScanStats, scan_records
from .text import printable
from .topics import EVENT_TOPIC_PREFIX, FOXGLOVE_SCHEMA_OF_TOPIC, RGB_TOPIC, DEPTH_TOPIC

_MAX_REPORTED = 20   # per kind of problem; a broken file should not print a million lines


@dataclass
class CheckReport:
    """Problems (the file is wrong) and notes (facts worth knowing) found by :func:`check`."""

    path: str
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    events: int = 0
    frames_decoded: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, problem: str) -> None:
        if len(self.problems) < _MAX_REPORTED * 5:
            self.problems.append(problem)


def check(path: str | os.PathLike[str], *, use_rerun: bool = True) -> CheckReport:
    """Check ``path``; see the module docstring for what is checked."""
    import cv2
    import numpy as np

    report = CheckReport(path=str(path))
    stats = ScanStats()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    parsed_schemas: dict[int, Any] = {}
    seqs: list[int] = []
    last_step = -1
    for record in scan_records(path, stats):
        if isinstance(record, Schema):
            schemas[record.id] = record
            try:
                parsed_schemas[record.id] = decode_body(record.data, f"schema {printable(record.name)}")
            except RecordingError as exc:
                report.add(str(exc))
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schemas.get(record.schema_id)
            want = FOXGLOVE_SCHEMA_OF_TOPIC.get(record.topic)
            if schema is None:
                report.add(f"channel {record.topic} has no schema")
            elif want and schema.name != want:
                report.add(f"{record.topic} uses schema {schema.name!r}, Foxglove needs {want!r}")
            if record.message_encoding != "json":
                report.add(f"{record.topic}: message encoding {record.message_encoding!r}, "
                           "expected 'json'")
        elif isinstance(record, Message):
            last_step = _check_message(report, record, channels, parsed_schemas, seqs, last_step, cv2, np)
    _check_structure(report, stats)
    _check_seqs(report, seqs)
    if use_rerun:
        _check_with_rerun(report, Path(path))
    return report


def _check_message(report: CheckReport, record: Message, channels: dict[int, Channel], parsed_schemas: dict[int, Any],
                   seqs: list[int], last_step: int, cv2: Any, np: Any) -> int:
    """Check one message; returns the highest step seen so far."""
    channel = channels.get(record.channel_id)
    if channel is None:
        report.add(f"message before its channel (channel id {record.channel_id})")
        return last_step
    where = f"{printable(channel.topic)} seq {record.sequence}"
    try:
        body = decode_body(record.data, where)
    except RecordingError as exc:
        report.add(str(exc))
        return last_step
    schema = parsed_schemas.get(channel.schema_id)
    if schema is not None:
        try:
            errors = validate(body, schema)
        except (TypeError, AttributeError, ValueError, RecursionError):
            # The file's own schema is as untrusted as its messages.
            errors = ["the file's schema for this channel is not a usable JSON schema"]
            parsed_schemas[channel.schema_id] = None
        for error in errors[:3]:
            report.add(f"{where}: {printable(error)}")
    if channel.topic.startswith(EVENT_TOPIC_PREFIX):
        report.events += 1
        try:
            check_event(body, where)  # against this code's schema, not only the file's
        except RecordingError as exc:
            report.add(printable(str(exc)))
            return last_step
        seqs.append(body["seq"])
        step = body.get("step", 0)
        if step < last_step:
            report.add(f"seq {body['seq']}: step went back from {last_step} to {step}")
        last_step = max(last_step, step)
        if int(record.sequence) != body["seq"] & 0xFFFFFFFF:
            report.add(f"{where}: MCAP sequence {record.sequence} != event seq")
    elif channel.topic == RGB_TOPIC and isinstance(body.get("data"), str):
        image = _decode_jpeg(cv2, np, body["data"])
        if image is None:
            report.add(f"{RGB_TOPIC} seq {record.sequence}: data is not a decodable JPEG")
        else:
            report.frames_decoded += 1
    elif channel.topic == DEPTH_TOPIC and isinstance(body.get("data"), str):
        step, height = body.get("step", 0), body.get("height", 0)
        if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**31 for v in (step, height)):
            report.add(f"{DEPTH_TOPIC} seq {record.sequence}: step/height are not whole numbers")
            return last_step
        expected = step * height
        got = _b64_len(body["data"])
        if got != expected:
            report.add(f"{DEPTH_TOPIC} seq {record.sequence}: {got} bytes, "
                       f"step*height = {expected}")
    return last_step


def _check_structure(report: CheckReport, stats: ScanStats) -> None:
    for reason in stats.chunks_bad:
        report.add(f"damaged {reason}")
    if not stats.has_footer:
        report.add(f"file is not closed ({stats.stopped_because}); run "
                   "`labconsole recordings recover FILE -o OUT` to make an indexed copy")
    elif stats.bytes_used + 8 != stats.bytes_total:   # footer is followed by the 8-byte magic
        report.add(f"{stats.bytes_total - stats.bytes_used - 8} unexpected bytes after the footer")
    if stats.data_section_crc_ok is False:
        report.add("data-section CRC does not match the bytes (the file was modified)")
    elif stats.data_section_crc_ok is None and stats.has_footer:
        report.notes.append("no data-section CRC recorded")
    report.notes.append(f"{stats.chunks_ok} chunks CRC-checked")


def _check_seqs(report: CheckReport, seqs: list[int]) -> None:
    if not seqs:
        report.add("no events in the recording")
        return
    if seqs[0] != 0:
        report.notes.append(f"first event has seq {seqs[0]} (not 0)")
    gaps = [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
    for a, b in gaps[:_MAX_REPORTED]:
        report.add(f"seq jumps from {a} to {b}" if b > a else f"seq goes back from {a} to {b}")


#: The deadline of ``rerun mcap check``: this much, plus a second per ``RERUN_CHECK_MB_PER_S`` MB
#: of file. Rerun's reader never returns on some damaged files (a 1 kB file with a few flipped
#: bits, found by ``bench fuzz``), so its silence past the deadline is a finding, not a wait.
RERUN_CHECK_BASE_S = 30.0
RERUN_CHECK_MB_PER_S = 20.0


def _check_with_rerun(report: CheckReport, path: Path) -> None:
    exe = rerun_cli()
    if exe is None:
        report.notes.append("rerun CLI not found; skipped `rerun mcap check`")
        return
    deadline = RERUN_CHECK_BASE_S + path.stat().st_size / (RERUN_CHECK_MB_PER_S * 1e6)
    bound = memory_bound(path)
    try:
        run = run_bounded([exe, "mcap", "check", str(path)], deadline, bound)
    except OSError as exc:
        report.notes.append(f"`rerun mcap check` could not be run ({exc.strerror}); skipped")
        return
    if run.timed_out:
        report.add(f"`rerun mcap check` did not finish in {deadline:.0f} s (its reader hangs on this file: damaged framing); "
                   "it was stopped")
    elif run.over_memory:
        report.add(f"`rerun mcap check` went past its {bound >> 20} MB memory bound on this file (its reader cannot read it: "
                   "damaged framing); it was stopped")
    elif run.returncode != 0:
        report.add("`rerun mcap check` failed: " + printable(_reader_error(run.output)))
    else:
        report.notes.append("`rerun mcap check` passed")


def _reader_error(output: str) -> str:
    """The reader's own error line (Rust's ``Error: ...``), without its styling and backtrace;
    else its last lines."""
    lines = [_ANSI_STYLE.sub("", line).strip() for line in output.splitlines()]
    # Its backtrace is framed by rules of box-drawing characters ("━━┅ Backtrace ┅━━").
    lines = [line for line in lines if line.replace("Backtrace", "").strip(_RULE_CHARS)]
    error = next((line for line in lines if line.startswith("Error:")), None)
    return error or " | ".join(lines[-5:]) or "no output"


_ANSI_STYLE = re.compile(r"\x1b\[[0-9;]*m")
_RULE_CHARS = "╺━┅╸ "


def _decode_jpeg(cv2: Any, np: Any, b64: str) -> Any:
    import base64

    try:
        raw = base64.b64decode(b64, validate=True)
    except ValueError:
        return None
    return cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)


def _b64_len(b64: str) -> int:
    return len(b64) * 3 // 4 - b64[-2:].count("=")
