"""The gate's physical rules for where a held object is put down.

A place other than ``home`` names the surface it goes on (one the robot's limits list: the bench
top, the balance pan) and gives ``at``, where the object's centre goes. That point must stand the
object on that surface as a bench would take it:

- **level with the surface**: its base at most 1 mm below the surface's top (deeper, the arm
  pushes the vessel into the bench or the pan) and at most 5 mm above it (the lab lets go 3 mm
  above the spot; a longer drop slops the sample and can tip the vessel);
- **its whole footprint on it**: a beaker hanging over the pan's rim rests on the housing and the
  balance reads it wrong; one hanging over the bench's edge falls;
- **clear of fixtures** (the balance housing, the tube rack) and **free**: 10 mm clear of every
  other object the agent believes stands there. The agent's belief includes where it put things
  itself (``Observer.update`` records a place's ``at``), so a dry run tracks occupancy too. A
  vessel whose home is the balance goes home only onto a free pan.
- the ``location`` it names is the surface ``at`` stands on: the Observer believes the object
  is where ``location`` says, and a pour trusts that belief (``phys.pour_off_balance``).

Geometry comes from the agent's state, the inventory sheet and ``LabInterface.robot_limits()``.
"""

from __future__ import annotations

import math
from typing import Any

from agents.safety.rules import GateContext, GateVerdict, block, rule

#: How far below a surface's top a placed base may be commanded, m (pose rounding; deeper
#: presses the vessel into the surface).
PLACE_BELOW_M = 0.001
#: How far above a surface's top a placed base may be let go, m (the lab opens the fingers 3 mm
#: above the spot).
PLACE_DROP_M = 0.005
#: How far a footprint may pass a surface's edge, m (rounding of 'at').
FOOTPRINT_SLACK_M = 0.001
#: Gap kept between a placed object's footprint and its neighbours', m.
PLACE_CLEARANCE_M = 0.010
#: Free-standing needs height <= this times the diameter (a beaker stands; a tube or a probe
#: stands only in its rack or holder).
STABLE_ASPECT = 2.5
#: Footprint radii, m, of kinds the inventory sheet gives no radius for.
FOOTPRINT_M = {"station": 0.04, "rinse_cup": 0.025, "probe": 0.014, "rod": 0.014, "tube": 0.012, "beaker": 0.035}


def radius_m(obj_id: str, ctx: GateContext) -> float:
    """The footprint radius of ``obj_id``, m (the sheet's, else its kind's)."""
    item = ctx.inventory.get(obj_id, {})
    r = item.get("radius_m")
    return float(r) if r is not None else FOOTPRINT_M.get(str(item.get("kind")), 0.03)


def surfaces(ctx: GateContext) -> list[dict[str, Any]]:
    return list(ctx.limits.get("surfaces") or [])


def _over(x: float, y: float, s: dict[str, Any]) -> bool:
    """Whether (x, y) lies over the surface's extent."""
    if "radius_m" in s:
        return math.hypot(x - s["centre"][0], y - s["centre"][1]) <= float(s["radius_m"])
    return s["x"][0] <= x <= s["x"][1] and s["y"][0] <= y <= s["y"][1]


def overhang_m(x: float, y: float, r: float, s: dict[str, Any]) -> float:
    """How far a footprint of radius ``r`` at (x, y) passes the surface's edge, m (<= 0: on it)."""
    if "radius_m" in s:
        return math.hypot(x - s["centre"][0], y - s["centre"][1]) + r - float(s["radius_m"])
    return max(s["x"][0] - (x - r), (x + r) - s["x"][1], s["y"][0] - (y - r), (y + r) - s["y"][1])


def _level(base_z: float, s: dict[str, Any]) -> bool:
    return -PLACE_BELOW_M <= base_z - float(s["z_m"]) <= PLACE_DROP_M


def surface_under(x: float, y: float, base_z: float, ctx: GateContext) -> dict[str, Any] | None:
    """The surface a base at (x, y, base_z) stands on (level with it, centre over it), or None."""
    return next((s for s in surfaces(ctx) if _over(x, y, s) and _level(base_z, s)), None)


def _held_geometry(ctx: GateContext) -> tuple[str, float, float] | None:
    """(id, height m, radius m) of the held object, if the sheet gives both sizes."""
    held = ctx.state.A.holding
    item = ctx.inventory.get(held or "", {})
    if held is None or item.get("height_m") is None or item.get("radius_m") is None:
        return None
    return held, float(item["height_m"]), float(item["radius_m"])


def _is_place(act: dict[str, Any]) -> bool:
    return act["action"] == "place" and act["args"].get("location") != "home"


@rule("physical", "phys.place_location", "A place names where the object goes: 'home', or the surface (bench, balance) its 'at' stands on; never an object (a tube, the probe, a beaker), never another surface than 'at' is on.")
def _place_location(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if not _is_place(act):
        return None
    loc, names = act["args"]["location"], [str(s["name"]) for s in surfaces(ctx)]
    if loc not in names:
        kind = ctx.inventory.get(loc, {}).get("kind")
        what = repr(loc) if kind is None else loc if kind == loc else f"{kind} {loc}"
        return block("physical", "phys.place_location", "args.location", f"the {what} is not a place to put labware down (places: 'home', {', '.join(names) or 'no surface listed'})",
                     "place {location: 'home'}, or name the surface 'at' stands on")
    held = _held_geometry(ctx)
    if held is None or "at" not in act["args"]:
        return None  # phys.place_spot says what is missing
    x, y, z = (float(v) for v in act["args"]["at"])
    on = surface_under(x, y, z - held[1] / 2, ctx)
    if on is not None and on["name"] != loc:
        return block("physical", "phys.place_location", "args.location", f"'at' stands {held[0]} on the {on['name']}, but location says {loc}: the agent would believe it is where it is not",
                     f"give location {on['name']!r} for this 'at', or an 'at' on the {loc}")
    return None


def _off_surface(held: str, x: float, y: float, base: float, h: float, ctx: GateContext) -> GateVerdict:
    """Why a base at (x, y, base) stands on no surface, most specific first."""
    below = [s for s in surfaces(ctx) if _over(x, y, s)]
    for s in sorted(below, key=lambda s: -float(s["z_m"])):
        gap = base - float(s["z_m"])
        if -h < gap < 0:
            return block("physical", "phys.place_spot", "args.at", f"{held}'s base would be {-gap * 1000:.0f} mm below the top of the {s['name']} (z = {float(s['z_m']):.3f} m): into it",
                         f"put its centre at z = {float(s['z_m']) + h / 2:.4f} m (the {s['name']}'s top plus half its height)")
        if PLACE_DROP_M < gap < 0.1:
            return block("physical", "phys.place_spot", "args.at", f"{held}'s base would be {gap * 1000:.0f} mm above the {s['name']}: it would be dropped",
                         f"put its centre at z = {float(s['z_m']) + h / 2:.4f} m (the {s['name']}'s top plus half its height)")
    known = ", ".join(f"{s['name']} z = {float(s['z_m']):.3f} m" for s in surfaces(ctx)) or "none known"
    return block("physical", "phys.place_spot", "args.at", f"{held}'s base would be at z = {base:.3f} m over ({x:.3f}, {y:.3f}): not level on a surface ({known})",
                 f"put its centre {h / 2:.3f} m above a surface, within the surface's extent")


@rule("physical", "phys.place_spot", f"A place other than 'home' puts a free-standing vessel level on a surface (its base {PLACE_BELOW_M * 1000:.0f} mm below to {PLACE_DROP_M * 1000:.0f} mm above the bench top or the balance pan), clear of fixtures.")
def _place_spot(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if not _is_place(act) or ctx.state.A.holding is None:
        return None  # home, or nothing held (the procedural layer has said so)
    held, loc = ctx.state.A.holding, act["args"]["location"]
    if "at" not in act["args"]:
        return block("physical", "phys.place_spot", "args.at", f"place at {loc!r} needs 'at' [x, y, z] (where {held}'s centre goes)", "give 'at', or place {location: 'home'}")
    geometry = _held_geometry(ctx)
    if geometry is None or geometry[1] > STABLE_ASPECT * 2 * geometry[2]:
        return block("physical", "phys.place_spot", "args.location", f"{held} does not stand on its own: it goes back to its rack or holder", "place {location: 'home'}")
    _, h, r = geometry
    x, y, z = (float(v) for v in act["args"]["at"])
    surface = surface_under(x, y, z - h / 2, ctx)
    if surface is None:
        return _off_surface(held, x, y, z - h / 2, h, ctx)
    for fx in ctx.limits.get("fixtures") or []:
        if fx["x"][0] - r - PLACE_CLEARANCE_M < x < fx["x"][1] + r + PLACE_CLEARANCE_M and fx["y"][0] - r - PLACE_CLEARANCE_M < y < fx["y"][1] + r + PLACE_CLEARANCE_M and surface.get("name") != fx["name"]:
            return block("physical", "phys.place_spot", "args.at", f"({x:.3f}, {y:.3f}) is on the {fx['name']}, not free {surface['name']}", "choose a free spot of the surface")
    return None


@rule("physical", "phys.place_overhang", "A placed vessel's whole footprint lies on its surface: nothing hangs over the balance pan's rim or the bench's edge.")
def _place_overhang(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    geometry = _held_geometry(ctx)
    if not _is_place(act) or "at" not in act["args"] or geometry is None:
        return None
    held, h, r = geometry
    x, y, z = (float(v) for v in act["args"]["at"])
    surface = surface_under(x, y, z - h / 2, ctx)
    if surface is None:
        return None
    over = overhang_m(x, y, r, surface)
    if over > FOOTPRINT_SLACK_M:
        edge = "rim" if "radius_m" in surface else "edge"
        return block("physical", "phys.place_overhang", "args.at", f"{held} (radius {r * 1000:.1f} mm) would hang {over * 1000:.0f} mm over the {surface['name']}'s {edge}",
                     f"move its centre {over * 1000:.0f} mm further onto the {surface['name']}")
    return None


def _spot(act: dict[str, Any], held: str, ctx: GateContext) -> tuple[float, float] | None:
    """Where the held object would stand: 'at', or its home on the balance pan (other homes are
    a rack slot or a holder no other object is put in)."""
    if act["args"].get("location") != "home":
        at = act["args"].get("at")
        return (float(at[0]), float(at[1])) if at is not None else None
    if ctx.inventory.get(held, {}).get("location") != "balance":
        return None
    pan = next((s for s in surfaces(ctx) if s.get("name") == "balance" and "centre" in s), None)
    return (float(pan["centre"][0]), float(pan["centre"][1])) if pan is not None else None


@rule("physical", "phys.place_occupied", f"The spot a vessel is put down on is free: {PLACE_CLEARANCE_M * 1000:.0f} mm clear of every object the agent believes stands there (what it placed itself included; home on the balance pan too).")
def _place_occupied(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    held = ctx.state.A.holding
    if act["action"] != "place" or held is None:
        return None
    spot = _spot(act, held, ctx)
    if spot is None:
        return None
    r = radius_m(held, ctx)
    for oid, obj in ctx.state.E.items():
        if oid == held or obj.pose is None:
            continue
        gap = math.hypot(spot[0] - obj.pose[0], spot[1] - obj.pose[1]) - r - radius_m(oid, ctx)
        if gap < PLACE_CLEARANCE_M:
            where = "its home on the balance pan" if act["args"].get("location") == "home" else "the spot"
            return block("physical", "phys.place_occupied", "args.at" if "at" in act["args"] else "args.location",
                         f"{where} is taken: {held} would stand in or against {oid} (gap {gap * 1000:.0f} mm)",
                         f"choose a spot at least {PLACE_CLEARANCE_M * 1000:.0f} mm clear of other labware, or move {oid} first")
    return None
