"""Strict parsing of what a language model emits as an action.

A model's reply is untrusted input. It becomes an action only if it is exactly one JSON object
of the wire shape ``{"action": str, "args": {...}}`` (an ``intent`` string may ride along), with

- no ``NaN``/``Infinity`` (not JSON, though Python's parser accepts them) and no number so large
  that it overflows to infinity;
- no duplicate keys at any depth (a parser would silently keep the last one, and the gate would
  judge a different action from the one a person reads in the raw output);
- no unknown fields, and arguments that match the skill's schema: a string is not a number, a
  boolean is not a number (the gate's interface layer, run here so the model can fix it).

Before anything else touches it, a reply is bounded: JSON nested at most ``MAX_DEPTH`` deep
(checked by a linear scan, so a 500-deep bomb never reaches a recursive parser or encoder), an
action name of at most ``MAX_ACTION_NAME`` characters, and every string normalised
(``clean_text``: lone surrogates and control characters become U+FFFD, so DuckDB and the
recorder never refuse a row).

Every refusal is a ``WireError`` with a code and a message written for the model: the policy
sends it back and asks again.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

ENVELOPE_KEYS = frozenset({"action", "args", "intent"})
# Integers beyond this have no physical meaning for any skill (and 10**400 is valid JSON).
MAX_INT_DIGITS = 15
#: Nesting a reply's action may have ({"action", "args": {"at": [..]}} is 3 deep).
MAX_DEPTH = 8
#: An action name is a skill's name, not a paragraph.
MAX_ACTION_NAME = 64
_REPLACEMENT = "\ufffd"
_FENCE = re.compile(r"^```(?:json)?\s*\n?(.*?)\n?```$", re.S)


class WireError(ValueError):
    """A reply that is not a well-formed action. ``code`` is machine-readable (``parse.*``)."""

    def __init__(self, code: str, message: str, field: str | None = None):
        super().__init__(message)
        self.code = code
        self.field = field
        #: The action as parsed, when it parsed but a later check (the gate's interface) refused it.
        self.candidate: Any = None

    def to_dict(self) -> dict[str, Any]:
        return {"code": self.code, "message": str(self), "field": self.field}


def _pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in items:
        if k in out:
            raise WireError("parse.duplicate_key", f"the key {k!r} appears twice in one object; give each key once", k)
        out[k] = v
    return out


def _constant(name: str) -> Any:
    raise WireError("parse.non_finite", f"{name} is not a JSON number; give a finite number")


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise WireError("parse.non_finite", f"the number {text[:20]} is too large (not finite); give a finite number")
    return value


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise WireError("parse.huge_number", f"the integer {text[:20]}... has more than {MAX_INT_DIGITS} digits; give a number in the skill's range")
    return int(text)


def clean_text(text: str) -> str:
    """``text`` with lone surrogates and control characters (but newline and tab) as U+FFFD."""
    if text.isascii() and text.isprintable():
        return text
    out = []
    for c in text:
        o = ord(c)
        bad = 0xD800 <= o <= 0xDFFF or (o < 0x20 and c not in "\n\t") or 0x7F <= o < 0xA0
        out.append(_REPLACEMENT if bad else c)
    return "".join(out)


def clean(value: Any) -> Any:
    """A JSON-like value with every string (keys too) passed through ``clean_text``."""
    if isinstance(value, str):
        return clean_text(value)
    if isinstance(value, dict):
        return {clean_text(k) if isinstance(k, str) else k: clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [clean(v) for v in value]
    return value


def json_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in JSON text, strings skipped (linear, no recursion)."""
    depth = deepest = 0
    in_string = escaped = False
    for c in text:
        if in_string:
            if escaped:
                escaped = False
            elif c == "\\":
                escaped = True
            elif c == '"':
                in_string = False
        elif c == '"':
            in_string = True
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
    return deepest


def value_depth(value: Any) -> int:
    """The nesting depth of a decoded JSON-like value (iterative)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            deepest = max(deepest, d)
            if d > MAX_DEPTH:
                break
            stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


def loads_strict(text: str) -> Any:
    """``json.loads`` that refuses NaN/Infinity, duplicate keys, overflowing numbers and
    nesting deeper than ``MAX_DEPTH``; strings come back normalised (``clean``)."""
    if json_depth(text) > MAX_DEPTH:
        raise WireError("parse.too_deep", f"the JSON is nested more than {MAX_DEPTH} deep; an action is {{\"action\": name, \"args\": {{...}}}} with flat arguments")
    try:
        return clean(json.loads(text, object_pairs_hook=_pairs, parse_constant=_constant, parse_float=_float, parse_int=_int))
    except WireError:
        raise
    except json.JSONDecodeError as exc:
        raise WireError("parse.not_json", f"not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}); reply with one JSON object") from None
    except (RecursionError, ValueError) as exc:
        raise WireError("parse.not_json", f"not valid JSON ({exc}); reply with one JSON object") from None


def json_object_text(content: str | None) -> str:
    """The reply's JSON object text: the whole reply, or the inside of one ```json fence."""
    if content is None or not content.strip():
        raise WireError("parse.empty", "the reply was empty; reply with one JSON object (or call one tool)")
    text = content.strip()
    m = _FENCE.match(text)
    if m:
        text = m.group(1).strip()
    if not (text.startswith("{") and text.endswith("}")):
        raise WireError("parse.not_object", "the reply must be exactly one JSON object and nothing around it, like {\"action\": \"observe\", \"args\": {}}")
    return text


def action_from_json(obj: Any) -> tuple[dict[str, Any], str]:
    """(action, intent) from a parsed JSON-mode reply."""
    if not isinstance(obj, dict):
        raise WireError("parse.not_object", "the reply must be a JSON object with 'action' and 'args'")
    unknown = sorted(set(obj) - ENVELOPE_KEYS)
    if unknown:
        raise WireError("parse.unknown_field", f"unknown top-level field(s) {unknown}; use only 'action', 'args' and optionally 'intent'", unknown[0])
    name = obj.get("action")
    if not isinstance(name, str) or not name:
        raise WireError("parse.missing_action", "'action' must be a non-empty string naming a skill", "action")
    _check_name(name)
    args = obj.get("args", {})
    if not isinstance(args, dict):
        raise WireError("parse.bad_args", "'args' must be a JSON object", "args")
    intent = obj.get("intent", "")
    if not isinstance(intent, str):
        raise WireError("parse.bad_intent", "'intent' must be a string", "intent")
    return {"action": name, "args": args}, intent


def action_from_tool_call(name: Any, arguments: Any) -> dict[str, Any]:
    """An action from an OpenAI-style tool call (``arguments`` is a JSON string, or an object
    from servers that decode it)."""
    if not isinstance(name, str) or not name:
        raise WireError("parse.missing_action", "the tool call has no function name")
    _check_name(name)
    name = clean_text(name)
    if isinstance(arguments, str):
        args = loads_strict(arguments) if arguments.strip() else {}
    elif isinstance(arguments, dict) or arguments is None:
        if value_depth(arguments) > MAX_DEPTH:
            raise WireError("parse.too_deep", f"the tool call's arguments are nested more than {MAX_DEPTH} deep; give flat arguments")
        # Already decoded by the server: re-encode and parse strictly (duplicate keys are gone
        # by now, but NaN and overflow are not).
        args = loads_strict(json.dumps(arguments or {}, allow_nan=True))
    else:
        raise WireError("parse.bad_args", "tool call arguments must be a JSON object")
    if not isinstance(args, dict):
        raise WireError("parse.bad_args", "tool call arguments must be a JSON object", "args")
    return {"action": name, "args": args}


def _check_name(name: str) -> None:
    if len(name) > MAX_ACTION_NAME:
        raise WireError("parse.bad_action_name", f"the action name is {len(name)} characters; an action name is one skill name (at most {MAX_ACTION_NAME} characters)", "action")


def parse_reply_content(content: str | None) -> tuple[dict[str, Any], str]:
    """(action, intent) from a JSON-mode reply's text."""
    return action_from_json(loads_strict(json_object_text(content)))


def parse_plan(content: str | None, max_actions: int = 40) -> list[dict[str, Any]]:
    """A one-shot plan (the Act method): ``{"plan": [action, ...]}``, each action strict."""
    obj = loads_strict(json_object_text(content))
    if not isinstance(obj, dict) or set(obj) != {"plan"} or not isinstance(obj["plan"], list):
        raise WireError("parse.bad_plan", "a plan must be {\"plan\": [{\"action\": ..., \"args\": {...}}, ...]} and nothing else")
    if not obj["plan"] or len(obj["plan"]) > max_actions:
        raise WireError("parse.bad_plan", f"a plan has 1 to {max_actions} actions")
    return [action_from_json(a)[0] for a in obj["plan"]]
