"""A recording is untrusted input: every message body is decoded and checked here, with bounds.

A file can carry valid checksums and still hold anything: a JSON ``null`` where an event belongs,
a string sequence number, NaN lab time, nesting ten thousand levels deep, a chunk that claims to
unpack to exabytes. Every reader (``read_events``, ``info``, ``check``, the Rerun export, the
console's replay) goes through :func:`decode_body` and :func:`check_event`, so anything
unexpected is a :class:`RecordingError` naming where it is, never a traceback, and memory stays
bounded by the limits below.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from typing import Any

from .errors import RecordingError
from .topics import EVENT_TYPES, schema_bytes

#: Largest message body decoded (a 4K RGB-D frame as base64 is ~30 MB).
MAX_MESSAGE_BYTES = 64 * 1024 * 1024
#: Largest chunk a scan decompresses (the writer's chunks hold one event each).
MAX_CHUNK_BYTES = 256 * 1024 * 1024
#: Deepest nesting of a decoded body (real events nest 5 levels).
MAX_DEPTH = 64
#: ``seq`` and ``step`` bounds (JSON numbers stay exact below 2**53).
MAX_INDEX = 2**53
#: Largest camera frame side, pixels.
MAX_IMAGE_SIDE = 16384


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON (the writer never writes NaN or Infinity)")


def depth(value: Any) -> int:
    """Nesting depth of a decoded JSON value, without recursion."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        deepest = max(deepest, level)
        if level > MAX_DEPTH:
            return level
        if isinstance(item, dict):
            stack.extend((v, level + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, level + 1) for v in item)
    return deepest


def decode_body(data: bytes, where: str) -> dict[str, Any]:
    """A message's JSON object, or RecordingError (too large, not JSON, NaN, too deep, not an object)."""
    if len(data) > MAX_MESSAGE_BYTES:
        raise RecordingError(f"{where}: message of {len(data)} bytes, more than the {MAX_MESSAGE_BYTES} a reader accepts")
    try:
        body = json.loads(data, parse_constant=_no_constant)
    except RecursionError:
        raise RecordingError(f"{where}: message nests too deeply to be an event") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise RecordingError(f"{where}: message is not JSON ({exc})") from None
    if not isinstance(body, dict):
        raise RecordingError(f"{where}: message is JSON {type(body).__name__}, not an object")
    if depth(body) > MAX_DEPTH:
        raise RecordingError(f"{where}: message nests more than {MAX_DEPTH} levels deep")
    return body


@lru_cache(maxsize=None)
def _schema(event_type: str) -> dict[str, Any]:
    name = f"labevolver.event.{event_type}" if event_type in EVENT_TYPES else "labevolver.event"
    return json.loads(schema_bytes(name))


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _index(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < MAX_INDEX


def check_event(body: dict[str, Any], where: str) -> dict[str, Any]:
    """The envelope checked against this code's schema for its type (never the file's own)."""
    kind = body.get("type")
    if not isinstance(kind, str) or not kind:
        raise RecordingError(f"{where}: event has no type")
    problems = []
    if not _index(body.get("seq")):
        problems.append(f"seq {body.get('seq')!r} is not a whole number in 0..2^53")
    if "step" in body and not _index(body["step"]):
        problems.append(f"step {body['step']!r} is not a whole number in 0..2^53")
    for key in ("t_lab", "t_wall"):
        if not _number(body.get(key)):
            problems.append(f"{key} {body.get(key)!r} is not a finite number")
    if not isinstance(body.get("data", {}), dict):
        problems.append("data is not an object")
    if not problems:
        problems = validate(body, _schema(kind))
    if problems:
        raise RecordingError(f"{where}: {kind} event does not match its schema: {problems[0]}")
    return body


def check_image(body: dict[str, Any], where: str) -> str:
    """The base64 ``data`` of a camera image message."""
    data = body.get("data")
    if not isinstance(data, str):
        raise RecordingError(f"{where}: image message without base64 data")
    return data


def image_side(value: Any, name: str, where: str) -> int:
    """A camera frame's width or height, checked."""
    if not isinstance(value, int) or isinstance(value, bool) or not 0 < value <= MAX_IMAGE_SIDE:
        raise RecordingError(f"{where}: camera {name} {value!r} is not a whole number in 1..{MAX_IMAGE_SIDE}")
    return value


def finite(value: Any, name: str, where: str) -> float:
    """A finite number from an event field, checked."""
    if not _number(value):
        raise RecordingError(f"{where}: {name} {value!r} is not a finite number")
    return float(value)


def validate(value: Any, schema: dict[str, Any], where: str = "") -> list[str]:
    """The subset of JSON Schema our schemas use: type, const, enum, required, properties,
    additionalProperties, minimum, maximum. Returns error strings (empty: valid)."""
    errors: list[str] = []
    kinds = schema.get("type")
    if kinds is not None:
        kinds = [kinds] if isinstance(kinds, str) else kinds
        if not any(_is_type(value, k) for k in kinds):
            return [f"{where or '.'}: expected {'/'.join(kinds)}, got {type(value).__name__}"]
    if "const" in schema and value != schema["const"]:
        errors.append(f"{where or '.'}: must be {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{where or '.'}: {value!r} not one of {schema['enum']}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{where or '.'}: {value} < minimum {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            errors.append(f"{where or '.'}: {value} > maximum {schema['maximum']}")
    if isinstance(value, dict):
        for key in schema.get("required", []):
            if key not in value:
                errors.append(f"{where}.{key}: required")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties")
        for key, sub in value.items():
            if key in props:
                errors += validate(sub, props[key], f"{where}.{key}")
            elif isinstance(extra, dict):
                errors += validate(sub, extra, f"{where}.{key}")
            elif extra is False:
                errors.append(f"{where}.{key}: not allowed")
    return errors


def _is_type(value: Any, kind: str) -> bool:
    return {
        "object": isinstance(value, dict), "array": isinstance(value, list),
        "string": isinstance(value, str), "boolean": isinstance(value, bool),
        "null": value is None,
        "integer": isinstance(value, int) and not isinstance(value, bool),
        "number": isinstance(value, (int, float)) and not isinstance(value, bool),
    }.get(kind, True)
