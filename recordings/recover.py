"""Rewrite every complete record of a damaged recording into a valid, indexed MCAP file."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from .errors import RecordingError
from .scan import ScanStats, open_recording, scan_records
from .topics import EVENT_TOPIC_PREFIX


@dataclass
class RecoveryReport:
    """What :func:`recover` kept and what it had to drop."""

    source: str
    output: str
    events: int = 0                  # envelope messages kept (one per event)
    messages: int = 0
    attachments: int = 0
    metadata: int = 0
    first_seq: int | None = None
    last_seq: int | None = None
    #: Gaps inside first..last as (first, last) spans, at most MAX_SPANS of them; ``missing``
    #: counts every missing seq. Never one list entry per seq: a crafted file with seqs 0 and
    #: 2**32-1 would need billions.
    missing_spans: list[tuple[int, int]] = field(default_factory=list)
    missing: int = 0
    source_was_complete: bool = False   # the source had its footer (it was closed normally)
    bytes_total: int = 0
    bytes_dropped: int = 0           # the unreadable tail
    chunks_skipped: list[str] = field(default_factory=list)
    resyncs: list[str] = field(default_factory=list)   # damaged stretches skipped inside the file
    bytes_skipped: int = 0
    stopped_because: str = ""

    @property
    def missing_seqs(self) -> list[int]:
        """The missing seqs one by one (the first MAX_LISTED of them)."""
        out: list[int] = []
        for a, b in self.missing_spans:
            out.extend(range(a, min(b, a + MAX_LISTED - len(out) - 1) + 1))
            if len(out) >= MAX_LISTED:
                break
        return out

    @property
    def events_lost(self) -> bool:
        """Whether damage inside the file cost events (a gap in seq, or a skipped chunk)."""
        return bool(self.missing or self.chunks_skipped)

    @property
    def damaged_inside(self) -> bool:
        """Whether anything before the end of the file had to be skipped or repaired."""
        return bool(self.chunks_skipped or self.resyncs)

    def summary(self) -> str:
        """One paragraph for the CLI."""
        lines = [f"recovered {self.events} events ({self.messages} messages, "
                 f"{self.attachments} attachments) from {self.source} into {self.output}"]
        if self.first_seq is not None:
            lines.append(f"seq {self.first_seq}..{self.last_seq}"
                         + (f", {self.missing} missing" if self.missing else ", no gaps"))
        if self.source_was_complete and not self.damaged_inside:
            lines.append("the source was closed normally; nothing was lost")
        elif not self.source_was_complete:
            lines.append(f"the source was cut short ({self.stopped_because}); "
                         f"dropped its last {self.bytes_dropped} bytes")
        for reason in self.resyncs:
            lines.append(f"repaired: {reason}")
        for reason in self.chunks_skipped:
            lines.append(f"skipped damaged {reason}")
        if self.missing:
            lines.append(f"WARNING: {self.missing} events lost inside the recording "
                         f"(seq {_ranges(self.missing_spans)})")
        elif self.chunks_skipped:
            lines.append("WARNING: damaged chunks were skipped; messages in them are lost "
                         "(no event envelope is missing)")
        return "\n".join(lines)


#: Most gap spans a report keeps, and most seqs ``missing_seqs`` lists.
MAX_SPANS = 1000
MAX_LISTED = 100_000


def _ranges(spans: list[tuple[int, int]], limit: int = 8) -> str:
    """``[(3, 5), (9, 9)]`` -> ``"3..5, 9"`` (at most ``limit`` ranges, then how many more)."""
    text = ", ".join(f"{a}..{b}" if a != b else f"{a}" for a, b in spans[:limit])
    return text + (f" and {len(spans) - limit} more stretches" if len(spans) > limit else "")


def gaps(seqs: list[int]) -> tuple[list[tuple[int, int]], int]:
    """The missing stretches of ``seqs`` (first MAX_SPANS) and how many seqs are missing in all."""
    spans: list[tuple[int, int]] = []
    missing = 0
    ordered = sorted(set(seqs))
    for a, b in zip(ordered, ordered[1:]):
        if b > a + 1:
            missing += b - a - 1
            if len(spans) < MAX_SPANS:
                spans.append((a + 1, b - 1))
    return spans, missing


def recover(path: str | os.PathLike[str], out_path: str | os.PathLike[str]) -> RecoveryReport:
    """Copy every complete, CRC-valid record of ``path`` into a new indexed MCAP ``out_path``.

    Schemas, channels, messages (in their original order), attachments and metadata are kept.
    The output is written with normal-size chunks and a full summary, so any MCAP reader, Foxglove
    and Rerun open it. It is written beside ``out_path`` as ``OUT.partial`` and renamed into
    place only when complete; on any failure nothing is left behind. Damage inside the source is
    skipped by resynchronising (see :mod:`recordings.scan`) and reported.

    Raises:
        RecordingError: the source is not a recording, its output exists or cannot be written,
            or not one event could be recovered.
    """
    src, dst = Path(path), Path(out_path)
    open_recording(src).close()  # not an MCAP file: fail before creating anything
    if src.resolve() == dst.resolve():
        raise RecordingError("recover writes a new file; give an output path other than the input")
    if dst.exists():
        raise RecordingError(f"{dst} exists and is not replaced; give a new output path")
    if not dst.parent.is_dir():
        raise RecordingError(f"cannot write {dst}: folder {dst.parent} does not exist")
    stats = ScanStats()
    report = RecoveryReport(source=str(src), output=str(dst))
    seqs: list[int] = []
    tmp = dst.with_name(dst.name + ".partial")
    try:
        _copy_records(src, tmp, stats, report, seqs)
        if report.events == 0:
            raise RecordingError(
                f"no event could be recovered from {src} ({stats.stopped_because or 'no valid chunk'}); "
                "nothing was written")
        os.replace(tmp, dst)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    report.source_was_complete = stats.has_footer
    report.bytes_total = stats.bytes_total
    report.bytes_dropped = stats.bytes_total - stats.bytes_used
    report.chunks_skipped = list(stats.chunks_bad)
    report.resyncs = list(stats.resyncs)
    report.bytes_skipped = stats.bytes_skipped
    report.stopped_because = stats.stopped_because
    if seqs:
        report.first_seq, report.last_seq = min(seqs), max(seqs)
        report.missing_spans, report.missing = gaps(seqs)
    return report


def _copy_records(src: Path, tmp: Path, stats: ScanStats, report: RecoveryReport, seqs: list[int]) -> None:
    with open(tmp, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD, enable_crcs=True,
                        enable_data_crcs=True)
        writer.start(profile="", library="labevolver-recording/1 (recovered)")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        pending_channels: dict[int, Channel] = {}
        envelope_channels: set[int] = set()   # source channel ids of /events/* topics
        for record in scan_records(src, stats):
            if isinstance(record, Schema):
                if record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                pending_channels.setdefault(record.id, record)
            elif isinstance(record, Message):
                cid = channel_ids.get(record.channel_id)
                if cid is None:
                    channel = pending_channels.get(record.channel_id)
                    if channel is None:
                        continue   # its channel record was in a damaged chunk
                    cid = writer.register_channel(channel.topic, channel.message_encoding,
                                                  schema_ids.get(channel.schema_id, 0),
                                                  dict(channel.metadata))
                    channel_ids[record.channel_id] = cid
                    if channel.topic.startswith(EVENT_TOPIC_PREFIX):
                        envelope_channels.add(record.channel_id)
                writer.add_message(cid, record.log_time, record.data, record.publish_time,
                                   record.sequence)
                report.messages += 1
                if record.channel_id in envelope_channels:
                    report.events += 1
                    seqs.append(record.sequence)
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name,
                                      record.media_type, record.data)
                report.attachments += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                report.metadata += 1
        writer.finish()
        out.flush()
        os.fsync(out.fileno())
