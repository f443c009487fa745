"""What is in a recording: topics, counts, time ranges, trial and metadata."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from mcap.records import Attachment, Channel, Metadata, Schema

from .decode import check_event, decode_body
from .scan import ScanStats, scan_records
from .text import printable
from .topics import EVENT_TOPIC_PREFIX
from .writer import METADATA_NAME


def recording_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summarise a recording (complete or truncated) by streaming it once.

    Returns a JSON-serialisable dict: ``trial_id``, ``lab_profile_id``, ``metadata`` (the
    ``labevolver.recording`` record), ``complete`` (closed normally), ``events``, ``messages``,
    ``topics`` (topic -> schema, encoding, message count), ``event_types`` (type -> count),
    ``seq`` range, ``steps`` range, ``t_lab`` and ``t_wall`` (s) ranges, ``attachments``
    (name -> media type, bytes), ``ended`` (its ``trial.end`` event is in it) and damage found
    (``chunks_skipped``, ``resyncs``, ``stopped_because``).
    """
    stats = ScanStats()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    topics: dict[str, dict[str, Any]] = {}
    event_types: dict[str, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, dict[str, Any]] = {}
    ranges: dict[str, list[float]] = {}
    messages = events = 0

    def widen(name: str, value: float) -> None:
        lo_hi = ranges.setdefault(name, [value, value])
        lo_hi[0], lo_hi[1] = min(lo_hi[0], value), max(lo_hi[1], value)

    for record in scan_records(path, stats):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schemas.get(record.schema_id)
            topics.setdefault(record.topic, {
                "schema": schema.name if schema else "", "encoding": record.message_encoding,
                "messages": 0})
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
        elif isinstance(record, Attachment):
            attachments[record.name] = {"media_type": record.media_type, "bytes": len(record.data)}
        elif hasattr(record, "channel_id") and record.channel_id in channels:
            topic = channels[record.channel_id].topic
            topics[topic]["messages"] += 1
            messages += 1
            widen("t_wall", record.log_time / 1e9)
            if topic.startswith(EVENT_TOPIC_PREFIX):
                events += 1
                event_types[topic[len(EVENT_TOPIC_PREFIX):]] = (
                    event_types.get(topic[len(EVENT_TOPIC_PREFIX):], 0) + 1)
                # Envelopes are small (camera pixels live on their own topics): cheap to parse.
                where = f"{path}: message on {printable(topic)} (MCAP seq {record.sequence})"
                body = check_event(decode_body(record.data, where), where)
                widen("seq", body["seq"])
                widen("step", body.get("step", 0))
                widen("t_lab", float(body["t_lab"]))
                if "trial_id" not in ranges:
                    ranges["trial_id"] = body.get("trial_id")  # type: ignore[assignment]

    rec_meta = metadata.get(METADATA_NAME, {})
    trial_id = rec_meta.get("trial_id") or ranges.get("trial_id")
    return {
        "path": str(Path(path)),
        "bytes": stats.bytes_total,
        "complete": stats.has_footer,
        "trial_id": trial_id,
        "lab_profile_id": rec_meta.get("lab_profile_id"),
        "metadata": metadata,
        "attachments": attachments,
        "events": events,
        "messages": messages,
        "event_types": event_types,
        "topics": topics,
        "seq": ranges.get("seq"),
        "steps": ranges.get("step"),
        "t_lab": ranges.get("t_lab"),
        "t_wall": ranges.get("t_wall"),
        "ended": "trial.end" in event_types,
        "chunks_skipped": stats.chunks_bad,
        "resyncs": stats.resyncs,
        "stopped_because": stats.stopped_because,
        "data_section_crc_ok": stats.data_section_crc_ok,
    }
