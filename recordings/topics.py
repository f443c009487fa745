"""How one event becomes MCAP messages, and how those messages become the event again.

Layout of a recording (documented in docs/recordings.md):

- ``/events/<type>`` (e.g. ``/events/sensor``, ``/events/trial.start``): exactly one message per
  event, the event dict itself, schema ``labevolver.event.<type>``. This is the source of truth
  for :func:`recordings.read_events`.
- ``/camera/rgb`` (``foxglove.CompressedImage``, JPEG) and ``/camera/depth``
  (``foxglove.RawImage``, 16UC1, mm): the pixels of a ``camera`` event. They are *moved* out of
  the envelope, not copied, so a frame is stored once; the envelope lists where they went.
- ``/log`` (``foxglove.Log``): a copy of every ``log`` event in Foxglove's shape (logs are small).
- ``/log/steps`` (``foxglove.Log``): one line per proposal, gate verdict, decision and dispatch,
  so Foxglove's Log panel reads the trial step by step (blocks and vetoes as warnings, faults as
  errors); the envelopes on ``/events/*`` stay the record.
- ``/events/llm``: every model request and its reply with tokens and latency, on a topic of its
  own like every event type (the requests a cassette file replays, beside the trial they drove).

A camera event's image messages are written *before* its envelope, and the envelope is what
makes an event count as recorded: after a crash, an image without its envelope is dropped, so
an event is either wholly in the file or not at all.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

SCHEMA_DIR = Path(__file__).parent / "schemas"

EVENT_TYPES = (
    "trial.start", "retrieval", "state", "proposal", "gate", "decision", "dispatch", "grasp",
    "checkpoint", "sensor", "camera", "memory", "llm", "assistance", "trial.end", "log",
)
EVENT_TOPIC_PREFIX = "/events/"
RGB_TOPIC = "/camera/rgb"
DEPTH_TOPIC = "/camera/depth"
LOG_TOPIC = "/log"
STEP_LOG_TOPIC = "/log/steps"
# Keys of a camera payload that travel on their own Foxglove topic.
MOVED_CAMERA_FIELDS = {"rgb_jpeg_b64": RGB_TOPIC, "depth_u16_b64": DEPTH_TOPIC}
PAYLOAD_TOPICS_KEY = "_payload_topics"
#: Images held for an envelope still to come (the writer puts them right before it).
MAX_PENDING_IMAGES = 8

# Foxglove's LogLevel enum.
FOXGLOVE_LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
FOXGLOVE_SCHEMA_OF_TOPIC = {
    RGB_TOPIC: "foxglove.CompressedImage",
    DEPTH_TOPIC: "foxglove.RawImage",
    LOG_TOPIC: "foxglove.Log",
    STEP_LOG_TOPIC: "foxglove.Log",
}
#: Event types with a line on STEP_LOG_TOPIC.
STEP_LOG_TYPES = frozenset({"proposal", "gate", "decision", "dispatch"})


@dataclass(frozen=True)
class OutMessage:
    """One MCAP message to write: topic, schema name and the JSON-serialisable body."""

    topic: str
    schema_name: str
    body: dict[str, Any]


def event_topic(event_type: str) -> str:
    """The envelope topic of an event type, e.g. ``/events/sensor``."""
    return EVENT_TOPIC_PREFIX + event_type


def event_schema_name(event_type: str) -> str:
    """Schema name of an event type's envelope; unknown types share a generic schema."""
    return f"labevolver.event.{event_type}" if event_type in EVENT_TYPES else "labevolver.event"


@lru_cache(maxsize=None)
def schema_bytes(schema_name: str) -> bytes:
    """The JSON schema kept in ``recordings/schemas/`` for ``schema_name``."""
    path = SCHEMA_DIR / f"{schema_name}.json"
    return path.read_bytes()


def foxglove_time(t_wall: float) -> dict[str, int]:
    """Foxglove ``time`` ({sec, nsec}) from Unix seconds."""
    ns = wall_ns(t_wall)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def wall_ns(t_wall: float) -> int:
    """Unix seconds to integer nanoseconds, the unit of MCAP log/publish time."""
    return max(0, int(round(float(t_wall) * 1e9)))


def split_event(event: dict[str, Any]) -> list[OutMessage]:
    """Messages for one event, in write order (image and log views first, envelope last)."""
    event_type = event["type"]
    out: list[OutMessage] = []
    envelope = event
    if event_type == "camera":
        data = dict(event["data"])
        moved = {}
        stamp = foxglove_time(event["t_wall"])
        frame_id = str(data.get("frame_id", "rgbd_camera"))
        rgb = data.pop("rgb_jpeg_b64", None)
        if rgb is not None:
            moved["rgb_jpeg_b64"] = RGB_TOPIC
            out.append(OutMessage(RGB_TOPIC, "foxglove.CompressedImage", {
                "timestamp": stamp, "frame_id": frame_id, "data": rgb, "format": "jpeg"}))
        depth = data.pop("depth_u16_b64", None)
        if depth is not None:
            moved["depth_u16_b64"] = DEPTH_TOPIC
            width = int(data["width"])
            out.append(OutMessage(DEPTH_TOPIC, "foxglove.RawImage", {
                "timestamp": stamp, "frame_id": frame_id, "width": width,
                "height": int(data["height"]), "encoding": "16UC1", "step": 2 * width,
                "data": depth}))
        envelope = {**event, "data": data, PAYLOAD_TOPICS_KEY: moved}
    elif event_type == "log":
        data = event["data"]
        out.append(OutMessage(LOG_TOPIC, "foxglove.Log", {
            "timestamp": foxglove_time(event["t_wall"]),
            "level": FOXGLOVE_LOG_LEVELS.get(str(data.get("level", "")).lower(), 0),
            "message": str(data.get("message", "")), "name": str(data.get("name", "")),
            "file": "", "line": 0}))
    elif event_type in STEP_LOG_TYPES:
        level, line = step_line(event)
        out.append(OutMessage(STEP_LOG_TOPIC, "foxglove.Log", {
            "timestamp": foxglove_time(event["t_wall"]), "level": FOXGLOVE_LOG_LEVELS[level], "message": line,
            "name": event_type, "file": "", "line": 0}))
    out.append(OutMessage(event_topic(event_type), event_schema_name(event_type), envelope))
    return out


def _act(action: Any) -> str:
    if not isinstance(action, dict):
        return str(action)
    args = action.get("args") if isinstance(action.get("args"), dict) else {}
    shown = " ".join(f"{k}={json.dumps(v, separators=(',', ':'))}" for k, v in args.items() if k not in ("at", "pose"))
    return f"{action.get('action', '?')} {shown}".strip()


def step_line(event: dict[str, Any]) -> tuple[str, str]:
    """(level, text) of a proposal, gate verdict, decision or dispatch for the step log."""
    t, d, step = event["type"], event.get("data") or {}, event.get("step", 0)
    if t == "proposal":
        return "info", f"step {step} proposal: {_act(d.get('action'))} ({d.get('intent', '')})"
    if t == "gate":
        if d.get("allowed"):
            return "info", f"step {step} gate PASS"
        return "warning", f"step {step} gate BLOCK {d.get('layer')}/{d.get('code')} {d.get('field') or ''}: {d.get('message')} (remedy: {d.get('remedy')})"
    if t == "decision":
        reason = f": {d['reason']}" if d.get("reason") else ""
        return ("warning" if d.get("kind") == "veto" else "info"), f"step {step} {str(d.get('kind', '?')).upper()} by {d.get('by')}{reason}"
    ok = bool(d.get("ok"))
    result = "ok" if ok else f"FAULT {d.get('fault')}: {d.get('message')}"
    return ("info" if ok else "error"), f"step {step} dispatch {_act(d.get('action'))} -> {result} ({d.get('lab_time_s', 0)} s lab time)"


class EventAssembler:
    """Turns decoded messages (file order) back into event dicts.

    Image messages are held until their envelope arrives; an envelope whose images are missing
    (a damaged chunk) still yields its event, without the missing fields.
    """

    def __init__(self) -> None:
        self._pending: dict[tuple[str, int], str] = {}

    def feed(self, topic: str, sequence: int, body: dict[str, Any]) -> dict[str, Any] | None:
        """Feed one message; returns the completed event when ``topic`` is an envelope."""
        if topic in (RGB_TOPIC, DEPTH_TOPIC):
            self._pending[(topic, sequence)] = body["data"]
            # An image whose envelope never came is dropped, not kept for ever.
            if len(self._pending) > MAX_PENDING_IMAGES:
                self._pending.pop(next(iter(self._pending)))
            return None
        if not topic.startswith(EVENT_TOPIC_PREFIX):
            return None
        moved = body.pop(PAYLOAD_TOPICS_KEY, None)
        if moved and isinstance(moved, dict) and isinstance(body.get("data"), dict):
            data = dict(body["data"])
            for field, field_topic in moved.items():
                if field not in MOVED_CAMERA_FIELDS or field_topic != MOVED_CAMERA_FIELDS[field]:
                    continue  # only the camera's own pixel fields travel on their own topics
                seq = body.get("seq")
                value = self._pending.pop((field_topic, seq & 0xFFFFFFFF), None) if isinstance(seq, int) else None
                if value is not None:
                    data[field] = value
            body["data"] = data
        return body


def encode(body: dict[str, Any]) -> bytes:
    """Compact, strict JSON (no NaN: other readers such as JSON.parse reject it)."""
    return json.dumps(body, separators=(",", ":"), allow_nan=False).encode()
