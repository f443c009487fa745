"""The gate's interface layer: the call is well formed.

Bounded (depth, size), clean text, a known action, typed, finite, in range, known objects and
reagents. Nothing here looks at the lab's state.
"""

from __future__ import annotations

import math
from typing import Any

import jsonschema

from agents.safety.rules import GateContext, GateVerdict, block, rule
from agents.skills.labskill import ALL_SKILLS

#: Nesting an action may have: the action, its args, a list inside them ({"args": {"at": [..]}}).
MAX_DEPTH = 4
#: Values (containers, strings, numbers) in one action, and characters of text in all.
MAX_NODES = 200
MAX_TEXT_CHARS = 4000
#: Longest action name echoed back in a message (a name is an identifier, not a paragraph).
ECHO_CHARS = 40


def echo(value: Any) -> str:
    """A short, printable rendering of an untrusted value for a message."""
    text = repr(value) if not isinstance(value, str) else value
    text = "".join(c if c.isprintable() and not 0xD800 <= ord(c) <= 0xDFFF else "?" for c in text[: ECHO_CHARS + 1])
    return repr(text[:ECHO_CHARS] + ("..." if len(text) > ECHO_CHARS else ""))


def measure(value: Any) -> tuple[int, int, int]:
    """(depth, nodes, text characters) of a JSON-like value, without recursion."""
    depth = nodes = chars = 0
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        v, d = stack.pop()
        nodes += 1
        if nodes > MAX_NODES:
            break
        if isinstance(v, dict):
            depth = max(depth, d)
            for k, item in v.items():
                chars += len(k) if isinstance(k, str) else 0
                stack.append((item, d + 1))
        elif isinstance(v, (list, tuple)):
            depth = max(depth, d)
            stack.extend((item, d + 1) for item in v)
        elif isinstance(v, str):
            chars += len(v)
    return depth, nodes, chars


def bad_char(text: str) -> str | None:
    """The first character a record must not hold: a lone surrogate or a control character."""
    for c in text:
        o = ord(c)
        if 0xD800 <= o <= 0xDFFF:
            return f"U+{o:04X} (a lone surrogate)"
        if (o < 0x20 and c not in "\n\t") or 0x7F <= o < 0xA0:
            return f"U+{o:04X} (a control character)"
    return None


@rule("interface", "intf.too_large", f"The call is small: nested at most {MAX_DEPTH} deep, at most {MAX_NODES} values and {MAX_TEXT_CHARS} characters of text.")
def _too_large(act: Any, ctx: GateContext) -> GateVerdict | None:
    depth, nodes, chars = measure(act)
    if depth > MAX_DEPTH or nodes > MAX_NODES or chars > MAX_TEXT_CHARS:
        what = f"nested {depth} deep" if depth > MAX_DEPTH else f"over {MAX_NODES} values" if nodes > MAX_NODES else f"{chars} characters of text"
        return block("interface", "intf.too_large", "args", f"the action is {what}", f"an action is {{\"action\": name, \"args\": {{...}}}} with flat arguments; at most {MAX_DEPTH} levels, {MAX_NODES} values, {MAX_TEXT_CHARS} characters")
    return None


@rule("interface", "intf.malformed", "The call is an object with 'action' (string) and 'args' (object).")
def _malformed(act: Any, ctx: GateContext) -> GateVerdict | None:
    if not isinstance(act, dict) or not isinstance(act.get("action"), str) or not isinstance(act.get("args", {}), dict):
        return block("interface", "intf.malformed", None, "an action must be {\"action\": str, \"args\": {...}}", "emit one JSON object with the keys 'action' and 'args'")
    extra = set(act) - {"action", "args"}
    if extra:
        keys = sorted(map(str, extra))
        return block("interface", "intf.malformed", keys[0][:ECHO_CHARS], f"unknown top-level keys {[k[:ECHO_CHARS] for k in keys[:5]]}", "keep only 'action' and 'args'")
    return None


def _strings(value: Any, path: str):
    stack = [(value, path)]
    while stack:
        v, p = stack.pop()
        if isinstance(v, str):
            yield p, v
        elif isinstance(v, dict):
            for k, item in v.items():
                if isinstance(k, str):
                    yield f"{p}.<key>", k
                stack.append((item, f"{p}.{k}"))
        elif isinstance(v, list):
            stack.extend((item, f"{p}[{i}]") for i, item in enumerate(v))


@rule("interface", "intf.bad_text", "Text holds no lone surrogates and no control characters (newline and tab are fine): every record must be storable.")
def _bad_text(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    for path, text in _strings(act, "action"):
        if (bad := bad_char(text)) is not None:
            field = "action" if path == "action.action" else path.removeprefix("action.")
            return block("interface", "intf.bad_text", field[:80], f"{field[:80]} holds {bad}", "write plain text")
    return None


@rule("interface", "intf.unknown_action", "The action type is a LabSkill.")
def _unknown_action(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] not in ALL_SKILLS:
        return block("interface", "intf.unknown_action", "action", f"unknown action {echo(act['action'])}", f"use one of: {', '.join(sorted(ALL_SKILLS))}")
    return None


def _non_finite_path(value: Any, path: str) -> str | None:
    if isinstance(value, float) and not math.isfinite(value):
        return path
    if isinstance(value, dict):
        for k, v in value.items():
            if (p := _non_finite_path(v, f"{path}.{k}")) is not None:
                return p
    if isinstance(value, list):
        for i, v in enumerate(value):
            if (p := _non_finite_path(v, f"{path}[{i}]")) is not None:
                return p
    return None


@rule("interface", "intf.non_finite", "No NaN or infinite numbers.")
def _non_finite(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if (path := _non_finite_path(act.get("args", {}), "args")) is not None:
        return block("interface", "intf.non_finite", path, "NaN or infinite number", "give a finite number")
    return None


_VALIDATORS = {name: jsonschema.Draft202012Validator(spec.args_schema) for name, spec in ALL_SKILLS.items()}


@rule("interface", "intf.schema", "Arguments match the skill's JSON schema (types, ranges, no unknown fields).")
def _schema(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    spec = ALL_SKILLS[act["action"]]
    errors = sorted(_VALIDATORS[spec.name].iter_errors(act.get("args", {})), key=lambda e: list(map(str, e.path)))
    if not errors:
        return None
    err = errors[0]
    field = ".".join(["args", *map(str, err.path)]) if err.path else "args"
    if err.validator == "additionalProperties":
        field = "args"
    if isinstance(err.instance, bool) and err.validator == "type":
        msg = f"{field}: booleans are not numbers"
    else:
        msg = f"{field}: {err.message[:300]}"
    props = ", ".join(f"{k} ({v.get('type', 'enum')})" for k, v in spec.args_schema["properties"].items()) or "none"
    return block("interface", "intf.schema", field, msg, f"{spec.name} takes: {props}")


_OBJECT_FIELDS = ("target", "object")


@rule("interface", "intf.unknown_object", "Named objects exist on the inventory sheet; a location is 'home', an object or a surface the robot's limits name (bench, balance).")
def _unknown_object(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    args = act.get("args", {})
    for key in _OBJECT_FIELDS:
        if key in args and args[key] not in ctx.inventory:
            return block("interface", "intf.unknown_object", f"args.{key}", f"no object {echo(args[key])} in this lab", f"use one of: {', '.join(sorted(ctx.inventory))}")
    surfaces = [str(s.get("name")) for s in ctx.limits.get("surfaces") or []]
    if "location" in args and args["location"] != "home" and args["location"] not in ctx.inventory and args["location"] not in surfaces:
        return block("interface", "intf.unknown_object", "args.location", f"no location {echo(args['location'])}", f"use 'home' or a surface: {', '.join(surfaces) or 'none listed'}")
    return None


@rule("interface", "intf.unknown_reagent", "A named reagent is stocked at one of the lab's stations.")
def _unknown_reagent(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    args = act.get("args", {})
    if "reagent" in args:
        reagents = sorted({i["reagent"] for i in ctx.inventory.values() if i.get("kind") == "station"})
        if args["reagent"] not in reagents:
            return block("interface", "intf.unknown_reagent", "args.reagent", f"no station holds {echo(args['reagent'])}", f"use one of: {', '.join(reagents)}")
    return None
