"""The gate's physical layer: the action is feasible under the agent's state s_t.

Where the gripper goes (the object is where the agent believes it, within reach of the arm's
envelope, graspable at all), where a pour goes (a vessel on the balance, whose reading closes its
loop; a tube asked for all it holds) and how much moves (a real minimum, no overflow, enough
reagent, the balance's capacity, the probe immersed). Where a held object is put down is the
layer's other module, ``agents.safety.placement``. Geometry comes from the agent's state and from
``LabInterface.robot_limits()``, never from the simulator.
"""

from __future__ import annotations

import math
from typing import Any

from agents.safety.rules import GateContext, GateVerdict, block, rule
from agents.skills.labskill import believed_mass_g, grip_force_needed_n

MIN_CONFIDENCE = 0.5
#: Kinds of labware a gripper closes on when the lab does not list its graspable objects.
GRASPABLE_KINDS = ("beaker", "tube", "probe", "rod")
#: How far a grasp point may lie from the object's believed grasp point, m (the robot's own
#: tolerance is 15 mm; the agent's pose estimate uses part of it).
GRASP_POSE_TOLERANCE_M = 0.010
#: The smallest amounts the dispenser and a pour deliver meaningfully, g.
MIN_DISPENSE_G = 0.005
MIN_POUR_G = 0.005


def _located(obj_id: str, field: str, ctx: GateContext) -> GateVerdict | None:
    obj = ctx.state.obj(obj_id)
    if obj is None or obj.pose is None or obj.confidence < MIN_CONFIDENCE:
        conf = 0.0 if obj is None else obj.confidence
        return block("physical", "phys.unlocated", field, f"{obj_id} is not located in the agent's state (confidence {conf:.2f}, needs {MIN_CONFIDENCE})", "observe {} to refresh the state from the camera")
    return None


def _graspable(obj_id: str, ctx: GateContext) -> bool:
    listed = ctx.limits.get("graspable")
    if listed is not None:
        return obj_id in listed
    return ctx.inventory.get(obj_id, {}).get("kind") in GRASPABLE_KINDS


@rule("physical", "phys.not_graspable", "Grasp only labware the gripper can hold (vessels and tools; never a station, the balance or the rinse cup).")
def _not_graspable(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] == "grasp" and not _graspable(act["args"]["object"], ctx):
        names = sorted(k for k in ctx.inventory if _graspable(k, ctx))
        return block("physical", "phys.not_graspable", "args.object", f"{act['args']['object']} cannot be grasped", f"grasp one of: {', '.join(names)}")
    return None


@rule("physical", "phys.unlocated", "Grasp objects, and stir, measure or pour into vessels, that the Observer has located with confidence >= 0.5.")
def _unlocated(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name, args = act["action"], act.get("args", {})
    if name == "grasp":
        return _located(args["object"], "args.object", ctx)
    if name in ("stir", "measure", "pour", "move_to") and args.get("target") in ctx.state.E and ctx.inventory.get(args["target"], {}).get("kind") != "station":
        return _located(args["target"], "args.target", ctx)
    return None


def _in_envelope(p: list[float], env: dict[str, Any]) -> str | None:
    """Why the tool-down tcp at ``p`` is outside the arm's reach envelope, or None."""
    sx, sy, sz = env["shoulder"]
    wrist = (p[0], p[1], p[2] + float(env.get("wrist_offset_m", 0.0)))
    dist = math.dist(wrist, (sx, sy, sz))
    if dist > float(env["r_max"]):
        return f"the wrist would be {dist:.3f} m from the shoulder, beyond the arm's {float(env['r_max']):.2f} m"
    horizontal = math.hypot(p[0] - sx, p[1] - sy)
    if horizontal < float(env.get("r_min_horizontal", 0.0)):
        return f"{horizontal:.3f} m from the base's axis, closer than the arm folds ({float(env['r_min_horizontal']):.2f} m)"
    return None


def _reach_points(act: dict[str, Any], ctx: GateContext) -> list[tuple[str, list[float]]]:
    """Where the tcp goes for this action (m, robot base frame), as the robot moves."""
    name, args = act["action"], act.get("args", {})
    points: list[tuple[str, list[float]]] = []
    at = [float(v) for v in args["at"]] if "at" in args else None
    if at is not None:
        if name == "place":
            held = ctx.inventory.get(ctx.state.A.holding or "", {})
            # The tcp holds the object at its grasp point, near its top.
            points.append(("args.at", [at[0], at[1], at[2] + max(float(held.get("height_m") or 0.0) / 2 - 0.007, 0.0)]))
        else:
            points.append(("args.at", at))
    for key in ("object", "target"):
        obj = ctx.state.obj(args.get(key, ""))
        if obj is not None and obj.pose is not None and at is None:
            points.append((f"args.{key}", list(obj.pose[:3])))
    return points


@rule("physical", "phys.reach", "Targets lie inside the arm's workspace and its reach envelope (shoulder distance, the folded zone near the base).")
def _reach(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    lo, hi = ctx.limits.get("reach_min"), ctx.limits.get("reach_max")
    env = ctx.limits.get("reach_envelope")
    for field, p in _reach_points(act, ctx):
        if lo is not None and hi is not None:
            for axis, (v, a, b) in enumerate(zip(p, lo, hi)):
                if not (a - 1e-9 <= v <= b + 1e-9):
                    return block("physical", "phys.reach", field, f"{'xyz'[axis]} = {v:.3f} m is outside the workspace [{a:.2f}, {b:.2f}] m", "choose a target within reach, or move the labware")
        if env is not None and (why := _in_envelope(p, env)) is not None:
            return block("physical", "phys.reach", field, f"[{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m is out of the arm's reach: {why}", "choose a target within reach, or move the labware")
    return None


@rule("physical", "phys.grasp_pose", f"A grasp point 'at' lies within {GRASP_POSE_TOLERANCE_M * 1000:.0f} mm of the object's believed grasp point.")
def _grasp_pose(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "grasp" or "at" not in act["args"]:
        return None
    obj = ctx.state.obj(act["args"]["object"])
    if obj is None or obj.pose is None:
        return None
    miss = math.dist([float(v) for v in act["args"]["at"]], obj.pose[:3])
    if miss > GRASP_POSE_TOLERANCE_M:
        where = [round(v, 4) for v in obj.pose[:3]]
        return block("physical", "phys.grasp_pose", "args.at", f"'at' is {miss * 1000:.0f} mm from where {obj.id} is believed to be {where}: the gripper would close on air or hit something", f"grasp at {where} (or leave 'at' out), or observe {{}} first")
    return None


@rule("physical", "phys.min_amount", f"Amounts are at least what the hardware delivers meaningfully (dispense >= {MIN_DISPENSE_G} g, pour >= {MIN_POUR_G} g).")
def _min_amount(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name = act["action"]
    least = {"dispense": MIN_DISPENSE_G, "add_reagent": MIN_DISPENSE_G, "pour": MIN_POUR_G}.get(name)
    if least is not None and float(act["args"]["mass_g"]) < least:
        return block("physical", "phys.min_amount", "args.mass_g", f"{act['args']['mass_g']:.3g} g is below the {least} g the hardware delivers meaningfully", f"give at least {least} g, or skip the addition")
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


@rule("physical", "phys.pour_off_balance", "A pour goes into a vessel the agent believes stands on the balance: the pour closes its loop on the balance's reading.")
def _pour_off_balance(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "pour":
        return None
    target = ctx.state.obj(act["args"]["target"])
    if target is None or target.location == "balance":
        return None
    where = f"on the {target.location}" if target.location else "somewhere the agent does not know"
    return block("physical", "phys.pour_off_balance", "args.target", f"{target.id} stands {where}, not on the balance: the pour's closed loop would weigh nothing and pour all it holds",
                 f"move {target.id} onto the balance pan first (grasp it, place {{location: 'balance', at: [...]}} or home), then pour")


#: A tube pours whole: once a 15 mL tube tilts past the flow onset its contents run out faster
#: than the balance loop can stop them (the lab, asked for 0.5 / 5 / 9.5 g of a 10 g tube,
#: delivered 9.7-9.8 g each time; ~0.25-0.4 g stays behind as film). Asking this much (or 5 %)
#: less than the tube holds still asks for all of it.
TUBE_WHOLE_SLACK_G = 0.3


@rule("physical", "phys.tube_pours_whole", f"A pour from a tube asks for all it holds (within {TUBE_WHOLE_SLACK_G} g or 5 %): a tube cannot meter part of its contents; dispense only what is needed into it.")
def _tube_pours_whole(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "pour":
        return None
    src = ctx.state.obj(ctx.state.A.holding or "")
    if src is None or src.kind != "tube" or not src.liquid_mass_g:
        return None  # unknown or empty contents: nothing to compare (proc.pour_empty)
    held = float(src.liquid_mass_g)
    least = held - max(TUBE_WHOLE_SLACK_G, 0.05 * held)
    if float(act["args"]["mass_g"]) < least:
        return block("physical", "phys.tube_pours_whole", "args.mass_g", f"{src.id} holds {held:.2f} g and pours whole: asking for {float(act['args']['mass_g']):.2f} g would still deliver ~{held:.1f} g",
                     f"pour all of it (mass_g {held:.2f}), or put it back and dispense only the amount needed into the tube")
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


@rule("physical", "phys.grasp_load", "A grasp's force holds what the object is believed to weigh (its tare and the liquid the state says it holds), carried and, for a vessel, tilted to pour, by the gripper's datasheet friction.")
def _grasp_load(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    gripper = ctx.limits.get("gripper")
    if act["action"] != "grasp" or not gripper:
        return None
    obj_id = act["args"]["object"]
    item = ctx.inventory.get(obj_id, {})
    mass = believed_mass_g(ctx.state.obj(obj_id), item)
    if mass is None:
        return None
    force = float(act["args"].get("force_n", gripper.get("default_force_n", 0.0)))
    need = grip_force_needed_n(mass, str(item.get("kind")), item.get("height_m"), gripper)
    if force < need:
        most = float(gripper.get("max_force_n", 70.0))
        remedy = f"grasp with force_n >= {need:.1f} N (at most {most:.0f} N)" if need <= most else f"{obj_id} is too heavy for the gripper: lighten it first (pour some out)"
        return block("physical", "phys.grasp_load", "args.force_n", f"{force:.1f} N a finger does not hold {obj_id}: ~{mass:.0f} g needs {need:.1f} N (carried and tilted, by the gripper's datasheet)", remedy)
    return None
