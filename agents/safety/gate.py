"""The safety gate Gamma(s_t, a_t) = interface AND procedural AND physical, checked before dispatch.

Each layer is a list of named rules. A rule returns None (pass) or a ``GateVerdict`` that
blocks, naming the layer, the rule code, the offending field, a message and a remedy. The first
block wins, in layer order: there is no point reasoning about the physics of a malformed call.
The gate reasons only on the agent's state s_t and the lab's inventory sheet, never on the
simulator.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Callable

import jsonschema

from agents.skills.labskill import ALL_SKILLS
from agents.state import LabState

LAYERS = ("interface", "procedural", "physical")


@dataclass(frozen=True)
class GateVerdict:
    allowed: bool
    layer: str | None = None
    code: str | None = None
    field: str | None = None
    message: str = ""
    remedy: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


ALLOW = GateVerdict(allowed=True, message="all rules passed")


@dataclass(frozen=True)
class GateContext:
    """What the gate may know: the agent's state, the inventory sheet and the robot's limits."""

    state: LabState
    inventory: dict[str, dict[str, Any]]
    limits: dict[str, Any]


Rule = Callable[[dict[str, Any], GateContext], GateVerdict | None]


@dataclass(frozen=True)
class RuleSpec:
    layer: str
    code: str
    description: str
    check: Rule


RULES: list[RuleSpec] = []


def rule(layer: str, code: str, description: str) -> Callable[[Rule], Rule]:
    def register(fn: Rule) -> Rule:
        RULES.append(RuleSpec(layer, code, description, fn))
        return fn

    return register


def block(layer: str, code: str, field: str | None, message: str, remedy: str) -> GateVerdict:
    return GateVerdict(False, layer, code, field, message, remedy)


def check(act: Any, ctx: GateContext, layers: tuple[str, ...] = LAYERS) -> GateVerdict:
    """Run every rule, layer by layer; return the first block or ALLOW.

    ``layers`` restricts the check (the LLM policy runs the interface layer on a reply before
    proposing it, so a model can fix a typo without spending a trial step).
    """
    for layer in layers:
        for spec in RULES:
            if spec.layer != layer:
                continue
            verdict = spec.check(act, ctx)
            if verdict is not None:
                return verdict
    return ALLOW


# --------------------------------------------------------------------------- interface


@rule("interface", "intf.malformed", "The call is an object with 'action' (string) and 'args' (object).")
def _malformed(act: Any, ctx: GateContext) -> GateVerdict | None:
    if not isinstance(act, dict) or not isinstance(act.get("action"), str) or not isinstance(act.get("args", {}), dict):
        return block("interface", "intf.malformed", None, "an action must be {\"action\": str, \"args\": {...}}", "emit one JSON object with the keys 'action' and 'args'")
    extra = set(act) - {"action", "args"}
    if extra:
        return block("interface", "intf.malformed", sorted(extra)[0], f"unknown top-level keys {sorted(extra)}", "keep only 'action' and 'args'")
    return None


@rule("interface", "intf.unknown_action", "The action type is a LabSkill.")
def _unknown_action(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] not in ALL_SKILLS:
        return block("interface", "intf.unknown_action", "action", f"unknown action {act['action']!r}", f"use one of: {', '.join(sorted(ALL_SKILLS))}")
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


@rule("interface", "intf.schema", "Arguments match the skill's JSON schema (types, ranges, no unknown fields).")
def _schema(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    spec = ALL_SKILLS[act["action"]]
    validator = jsonschema.Draft202012Validator(spec.args_schema)
    errors = sorted(validator.iter_errors(act.get("args", {})), key=lambda e: list(e.path))
    if not errors:
        return None
    err = errors[0]
    field = ".".join(["args", *map(str, err.path)]) if err.path else "args"
    if err.validator == "additionalProperties":
        field = "args"
    if isinstance(err.instance, bool) and err.validator == "type":
        msg = f"{field}: booleans are not numbers"
    else:
        msg = f"{field}: {err.message}"
    props = ", ".join(f"{k} ({v.get('type', 'enum')})" for k, v in spec.args_schema["properties"].items()) or "none"
    return block("interface", "intf.schema", field, msg, f"{spec.name} takes: {props}")


_OBJECT_FIELDS = ("target", "object")


@rule("interface", "intf.unknown_object", "Named objects and locations exist on the inventory sheet.")
def _unknown_object(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    args = act.get("args", {})
    for key in _OBJECT_FIELDS:
        if key in args and args[key] not in ctx.inventory:
            return block("interface", "intf.unknown_object", f"args.{key}", f"no object {args[key]!r} in this lab", f"use one of: {', '.join(sorted(ctx.inventory))}")
    if "location" in args and args["location"] != "home" and args["location"] not in ctx.inventory:
        return block("interface", "intf.unknown_object", "args.location", f"no location {args['location']!r}", "use 'home' or an object id")
    return None


@rule("interface", "intf.unknown_reagent", "A named reagent is stocked at one of the lab's stations.")
def _unknown_reagent(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    args = act.get("args", {})
    if "reagent" in args:
        reagents = sorted({i["reagent"] for i in ctx.inventory.values() if i.get("kind") == "station"})
        if args["reagent"] not in reagents:
            return block("interface", "intf.unknown_reagent", "args.reagent", f"no station holds {args['reagent']!r}", f"use one of: {', '.join(reagents)}")
    return None


# --------------------------------------------------------------------------- procedural

_NEEDS_HELD_KIND = {"dispense": ("tube",), "pour": ("tube", "beaker"), "stir": ("rod",), "measure": ("probe",), "rinse": ("probe",), "place": None}


def _held(ctx: GateContext) -> tuple[str | None, str | None]:
    held = ctx.state.A.holding
    kind = ctx.inventory.get(held, {}).get("kind") if held else None
    return held, kind


@rule("procedural", "proc.hands_full", "Grasp only with an empty gripper.")
def _hands_full(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    held, _ = _held(ctx)
    if act["action"] == "grasp" and held is not None:
        return block("procedural", "proc.hands_full", "args.object", f"already holding {held}", f"place {held} first (place {{location: 'home'}})")
    return None


@rule("procedural", "proc.nothing_held", "Skills that work with a held object (dispense, pour, stir, measure, rinse, place) have one.")
def _nothing_held(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name = act["action"]
    if name in _NEEDS_HELD_KIND and ctx.state.A.holding is None:
        return block("procedural", "proc.nothing_held", "action", f"{name} needs something in the gripper", "grasp the right object first")
    return None


@rule("procedural", "proc.wrong_tool", "Each skill needs the right kind of thing in the gripper (a tube to dispense, the rod to stir, the probe to measure).")
def _wrong_tool(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name = act["action"]
    allowed = _NEEDS_HELD_KIND.get(name)
    held, kind = _held(ctx)
    if allowed is None or held is None or kind in allowed:
        return None
    return block("procedural", "proc.wrong_tool", "action", f"{name} needs a {' or '.join(allowed)}, the gripper holds {held} ({kind})", f"place {held}, then grasp a {allowed[0]}")


@rule("procedural", "proc.wrong_station", "Dispense a reagent only into the tube that belongs to its station (no cross-contamination).")
def _wrong_station(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "dispense":
        return None
    held, _ = _held(ctx)
    tube_reagent = ctx.inventory.get(held or "", {}).get("reagent")
    if tube_reagent is not None and tube_reagent != act["args"]["reagent"]:
        return block("procedural", "proc.wrong_station", "args.reagent", f"{held} is the {tube_reagent} tube", f"use the tube of the {act['args']['reagent']} station")
    return None


@rule("procedural", "proc.pour_empty", "Do not pour from an empty vessel.")
def _pour_empty(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "pour":
        return None
    held, _ = _held(ctx)
    src = ctx.state.obj(held or "")
    # Unknown content (None: a source vessel nobody weighed) is not an empty vessel.
    if src is not None and src.liquid_mass_g is not None and src.liquid_mass_g <= 0.0:
        return block("procedural", "proc.pour_empty", "action", f"{held} is empty", "dispense into it first")
    return None


@rule("procedural", "proc.unstirred", "Measure a solution only after stirring it since the last addition.")
def _unstirred(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "measure":
        return None
    target = ctx.state.obj(act["args"]["target"])
    if target is not None and not target.stirred_since_addition:
        return block("procedural", "proc.unstirred", "args.target", f"{target.id} was not stirred since the last addition: the reading would drift", "stir it (stir {target, duration_s}) before measuring")
    return None


@rule("procedural", "proc.probe_dirty", "Rinse the probe between solutions (carry-over).")
def _probe_dirty(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "measure":
        return None
    probe = ctx.state.obj("probe")
    if probe is not None and not probe.clean and probe.last_in != act["args"]["target"]:
        return block("procedural", "proc.probe_dirty", "action", "the probe was not rinsed since it was last in another solution", "rinse {} first")
    return None


@rule("procedural", "proc.bad_target", "Stir, measure and pour go into a beaker, never into a tube, a station or a tool, nor from a vessel into itself.")
def _bad_target(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name, args = act["action"], act.get("args", {})
    if name not in ("stir", "measure", "pour"):
        return None
    target = args.get("target", "")
    if ctx.inventory.get(target, {}).get("kind") != "beaker":
        beakers = sorted(k for k, v in ctx.inventory.items() if v.get("kind") == "beaker")
        return block("procedural", "proc.bad_target", "args.target", f"{name} goes into a beaker, not {target}", f"target {' or '.join(beakers) or 'a beaker'}")
    if name == "pour" and target == ctx.state.A.holding:
        return block("procedural", "proc.bad_target", "args.target", f"cannot pour {target} into itself", "pour into another beaker")
    return None


@rule("procedural", "proc.tool_in_hand_to_finish", "Finish with an empty gripper: nothing is left hanging over the bench.")
def _finish_empty_handed(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] == "finish" and ctx.state.A.holding is not None:
        return block("procedural", "proc.tool_in_hand_to_finish", "action", f"still holding {ctx.state.A.holding}", "place it (place {location: 'home'}) before finishing")
    return None


# --------------------------------------------------------------------------- physical


def _located(obj_id: str, field: str, ctx: GateContext) -> GateVerdict | None:
    obj = ctx.state.obj(obj_id)
    if obj is None or obj.pose is None or obj.confidence < MIN_CONFIDENCE:
        conf = 0.0 if obj is None else obj.confidence
        return block("physical", "phys.unlocated", field, f"{obj_id} is not located in the agent's state (confidence {conf:.2f}, needs {MIN_CONFIDENCE})", "observe {} to refresh the state from the camera")
    return None


MIN_CONFIDENCE = 0.5


@rule("physical", "phys.unlocated", "Grasp objects, and stir, measure or pour into vessels, that the Observer has located with confidence >= 0.5.")
def _unlocated(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name, args = act["action"], act.get("args", {})
    if name == "grasp":
        return _located(args["object"], "args.object", ctx)
    if name in ("stir", "measure", "pour", "move_to") and args.get("target") in ctx.state.E and ctx.inventory.get(args["target"], {}).get("kind") != "station":
        return _located(args["target"], "args.target", ctx)
    return None


@rule("physical", "phys.reach", "Targets lie inside the arm's workspace.")
def _reach(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    args = act.get("args", {})
    lo, hi = ctx.limits.get("reach_min"), ctx.limits.get("reach_max")
    if lo is None or hi is None:
        return None
    points: list[tuple[str, list[float]]] = []
    if "at" in args:
        points.append(("args.at", list(args["at"])))
    for key in ("object", "target"):
        obj = ctx.state.obj(args.get(key, ""))
        if obj is not None and obj.pose is not None and "at" not in args:
            points.append((f"args.{key}", obj.pose[:3]))
    for field, p in points:
        for axis, (v, a, b) in enumerate(zip(p, lo, hi)):
            if not (a - 1e-9 <= v <= b + 1e-9):
                return block("physical", "phys.reach", field, f"{'xyz'[axis]} = {v:.3f} m is outside the workspace [{a:.2f}, {b:.2f}] m", "choose a target within reach, or move the labware")
    return None


def _volume_ml(obj: Any) -> float:
    # Aqueous samples: 1 g ~ 1 mL is the agent's own working assumption.
    return float(obj.liquid_mass_g or 0.0)


@rule("physical", "phys.overflow", "No addition overflows its vessel (kept below 90 % of capacity).")
def _overflow(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name, args = act["action"], act.get("args", {})
    if name == "dispense":
        vessel = ctx.state.obj(ctx.state.A.holding or "")
    elif name == "pour":
        vessel = ctx.state.obj(args["target"])
    else:
        return None
    if vessel is None or vessel.capacity_ml is None:
        return None
    after = _volume_ml(vessel) + float(args["mass_g"])
    limit = 0.9 * vessel.capacity_ml
    if after > limit:
        return block("physical", "phys.overflow", "args.mass_g", f"{vessel.id} would hold ~{after:.1f} mL, above 90 % of its {vessel.capacity_ml:.0f} mL", f"add at most {max(limit - _volume_ml(vessel), 0):.1f} g")
    return None


@rule("physical", "phys.pour_more_than_held", "Do not pour more than the held vessel contains.")
def _pour_more(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "pour":
        return None
    src = ctx.state.obj(ctx.state.A.holding or "")
    if src is not None and src.liquid_mass_g is not None and act["args"]["mass_g"] > src.liquid_mass_g + 0.05:
        return block("physical", "phys.pour_more_than_held", "args.mass_g", f"{src.id} holds {src.liquid_mass_g:.2f} g, asked to pour {act['args']['mass_g']:.2f} g", f"pour at most {src.liquid_mass_g:.2f} g")
    return None


@rule("physical", "phys.reagent_left", "Enough reagent is left in the station's bottle for the dispense.")
def _reagent_left(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "dispense":
        return None
    reagent = act["args"]["reagent"]
    for item in ctx.inventory.values():
        if item.get("kind") == "station" and item.get("reagent") == reagent:
            left = item.get("stock_ml")
            if left is None:
                return None
            # The sheet's stock at the start of the trial, less what this trial dispensed.
            left = float(left) - ctx.state.dispensed_g.get(reagent, 0.0)
            if act["args"]["mass_g"] > left:
                return block("physical", "phys.reagent_left", "args.mass_g", f"only ~{max(left, 0.0):.1f} mL of {reagent} left", "refill the bottle or use less")
    return None


@rule("physical", "phys.balance_capacity", "The balance's load stays below its capacity.")
def _balance_capacity(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "pour":
        return None
    cap = ctx.limits.get("balance_capacity_g")
    reading = ctx.state.O.balance_g
    if cap is None or reading is None:
        return None
    if reading + act["args"]["mass_g"] > cap:
        return block("physical", "phys.balance_capacity", "args.mass_g", f"balance would read {reading + act['args']['mass_g']:.1f} g, capacity {cap:.0f} g", "pour less or use a smaller vessel")
    return None


@rule("physical", "phys.immersion", "The probe's junction is immersed: enough liquid in the vessel to measure.")
def _immersion(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "measure":
        return None
    vessel = ctx.state.obj(act["args"]["target"])
    item = ctx.inventory.get(act["args"]["target"], {})
    radius_m = item.get("radius_m")
    min_depth = ctx.limits.get("probe_min_immersion_m", 0.01)
    if vessel is None or radius_m is None:
        return None
    depth = _volume_ml(vessel) * 1e-6 / (math.pi * radius_m**2)
    if depth < min_depth:
        return block("physical", "phys.immersion", "args.target", f"liquid depth ~{depth * 100:.1f} cm is below the probe's {min_depth * 100:.1f} cm immersion depth", "add liquid before measuring")
    return None


def rules_table() -> list[dict[str, str]]:
    """Every rule, for docs, the console and ``labconsole validate``."""
    return [{"layer": r.layer, "code": r.code, "description": r.description} for r in RULES]
