"""The gate's procedural layer: the action is consistent with progress.

Grasp with an empty hand, the right tool for each skill, the right tube for each station, stir
before measuring, rinse between solutions, pour into beakers only, finish empty-handed.
"""

from __future__ import annotations

from typing import Any

from agents.safety.rules import GateContext, GateVerdict, block, rule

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
