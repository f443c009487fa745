"""Gate rules of weighing and of the skills a scientist recovers with.

Procedural and physical rules (registered into the gate's layers like the others) for:

- **weighing**: a pour the balance weighs starts from a zeroed balance, a pour of part of a
  vessel goes into one on the balance (only a pour of everything may go elsewhere), a tare is
  made with an empty hand and never tares away what a pour already weighed;
- **spare bottles** (``swap_bottle``): a station, an empty hand, a spare on the shelf, and a
  bottle that is really low;
- **the lab assistant** (``request_assistance``): never the same request after a "cannot",
  and never a request the robot does not need (a station already in reach, a bottle not low);
- **moving the sample** (``transfer_sample``): into an empty beaker, one that holds it below
  90 % of its capacity and deep enough for the probe.

Every rule reads the agent's state s_t, the inventory sheet and the robot's limits, as the
rest of the gate does.
"""

from __future__ import annotations

import math
from typing import Any

from agents.safety.physical import _in_envelope
from agents.safety.rules import GateContext, GateVerdict, block, rule

#: A bottle with less than this left is low enough to swap or replace, mL.
LOW_BOTTLE_ML = 20.0
#: Kept below this share of a beaker's capacity (the overflow rule's 90 %).
FILL_LIMIT = 0.9


def _volume_ml(obj: Any) -> float:
    return float(obj.liquid_mass_g or 0.0) if obj is not None else 0.0


def _station(ctx: GateContext, target: str) -> dict[str, Any] | None:
    item = ctx.inventory.get(target)
    return item if item is not None and item.get("kind") == "station" else None


def _stock_left(ctx: GateContext, item: dict[str, Any]) -> float | None:
    left = item.get("stock_ml")
    return None if left is None else float(left) - ctx.state.dispensed_g.get(str(item.get("reagent")), 0.0)


# --------------------------------------------------------------------------- weighing


@rule("physical", "phys.balance_not_zeroed", "A pour the balance weighs starts from a zeroed balance: tared with its target on the pan, nothing put on or taken off since.")
def _balance_not_zeroed(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "pour":
        return None
    target = ctx.state.obj(act["args"]["target"])
    if target is None or target.location != "balance" or ctx.state.O.balance_zeroed is not False:
        return None
    reading = ctx.state.O.balance_g
    shown = f" (it reads {reading:.2f} g)" if reading is not None else ""
    return block("physical", "phys.balance_not_zeroed", "args.target", f"the balance was not zeroed with {target.id} on its pan{shown}: it would not weigh this pour",
                 "tare {} first, with the target on the pan")


@rule("procedural", "proc.tare_hand_full", "Tare with an empty hand: nothing the arm holds may rest on or hang over the pan while the balance is zeroed.")
def _tare_hand_full(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    held = ctx.state.A.holding
    if act["action"] == "tare" and held is not None:
        return block("procedural", "proc.tare_hand_full", "action", f"the gripper holds {held}: a tare now could zero part of its weight", f"place {held} first, then tare")
    return None


@rule("procedural", "proc.tare_loses_weighing", "Never tare away what a pour into the vessel on the balance already weighed (only before the first such pour).")
def _tare_loses_weighing(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "tare":
        return None
    on_pan = {k for k, o in ctx.state.E.items() if o.location == "balance"}
    weighed = [p for p in ctx.state.pours if p.get("target") in on_pan and float(p.get("delivered_g") or 0.0) > 0.0]
    if weighed and ctx.state.O.balance_zeroed is not False:
        return block("procedural", "proc.tare_loses_weighing", "action", f"{weighed[-1]['target']} on the balance already weighed {sum(float(p['delivered_g']) for p in weighed):.2f} g of pours: a tare would lose it",
                     "read the balance instead (observe {}); tare only before the first pour")
    return None


# --------------------------------------------------------------------------- spare bottles


@rule("procedural", "proc.swap_not_a_station", "A bottle is swapped on a reagent station of the sheet.")
def _swap_not_a_station(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "swap_bottle" or _station(ctx, act["args"]["target"]) is not None:
        return None
    stations = sorted(k for k, v in ctx.inventory.items() if v.get("kind") == "station")
    return block("procedural", "proc.swap_not_a_station", "args.target", f"{act['args']['target']} is not a reagent station", f"target one of: {', '.join(stations)}")


@rule("procedural", "proc.swap_hand_full", "A bottle swap needs an empty hand.")
def _swap_hand_full(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    held = ctx.state.A.holding
    if act["action"] != "swap_bottle" or held is None:
        return None
    return block("procedural", "proc.swap_hand_full", "action", f"a bottle swap needs an empty hand; the gripper holds {held}", f"place {held} first (place {{location: 'home'}})")


@rule("procedural", "proc.no_spare_bottle", "A bottle is swapped only for a spare the shelf holds (the sheet lists it).")
def _no_spare_bottle(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "swap_bottle":
        return None
    target = act["args"]["target"]
    item = _station(ctx, target)
    spares = [v for v in ctx.inventory.values() if v.get("kind") == "spare_bottle" and v.get("station") == target and float(v.get("stock_ml") or 0.0) > 0.0]
    if item is None or spares:
        return None
    return block("procedural", "proc.no_spare_bottle", "args.target", f"the shelf holds no spare {item.get('reagent')} bottle",
                 "ask for a new bottle (request_assistance {request: 'replace_bottle'}) or use another reagent")


@rule("physical", "phys.bottle_not_low", f"Swap or replace a bottle only when it is low (below {LOW_BOTTLE_ML:.0f} mL left): a spare is not wasted on a bottle that still dispenses.")
def _bottle_not_low(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    name, args = act["action"], act.get("args", {})
    if name != "swap_bottle" and not (name == "request_assistance" and args.get("request") == "replace_bottle"):
        return None
    item = _station(ctx, args.get("target", ""))
    left = None if item is None else _stock_left(ctx, item)
    if left is not None and left >= LOW_BOTTLE_ML:
        return block("physical", "phys.bottle_not_low", "args.target", f"the {item.get('reagent')} bottle still holds ~{left:.0f} mL", "dispense from it; swap it when it runs low")
    return None


# --------------------------------------------------------------------------- the lab assistant


@rule("procedural", "proc.assist_declined", "Do not ask the person at the bench again for a job they answered they cannot do in this trial.")
def _assist_declined(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "request_assistance":
        return None
    key = f"{act['args'].get('request')}:{act['args'].get('target')}"
    if key in ctx.state.declined:
        return block("procedural", "proc.assist_declined", "args.request", f"this trial's answer to {act['args'].get('request')} {act['args'].get('target')} was: cannot",
                     "find another way (another reagent, another vessel), or finish with a report")
    return None


@rule("physical", "phys.assist_not_needed", "Ask for a station or labware to be moved only when it lies beyond the arm's reach (or the camera cannot find it).")
def _assist_not_needed(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "request_assistance" or act["args"].get("request") != "move_into_reach":
        return None
    target = act["args"].get("target", "")
    obj = ctx.state.obj(target)
    env = ctx.limits.get("reach_envelope")
    if obj is None or obj.pose is None or obj.confidence < 0.5 or env is None:
        return None  # not located: a person can find it
    if _in_envelope(list(obj.pose[:3]), env) is None:
        return block("physical", "phys.assist_not_needed", "args.target", f"{target} is within the arm's reach", f"grasp or use {target} directly")
    return None


# --------------------------------------------------------------------------- moving the sample


@rule("physical", "phys.transfer_target", "Move the sample only into an empty beaker that holds it below 90 % of its capacity, deep enough for the probe.")
def _transfer_target(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if act["action"] != "transfer_sample":
        return None
    target_id = act["args"]["target"]
    item, target = ctx.inventory.get(target_id, {}), ctx.state.obj(target_id)
    source = ctx.state.obj(ctx.state.sample_vessel())
    if item.get("kind") != "beaker" or target is None or source is None or target_id == source.id:
        return block("physical", "phys.transfer_target", "args.target", f"{target_id} is not another beaker", "transfer into an empty beaker of the bench")
    if _volume_ml(target) > 0.0:
        return block("physical", "phys.transfer_target", "args.target", f"{target_id} is not empty (~{_volume_ml(target):.1f} mL): the sample would mix with it", "transfer into an empty beaker")
    sample = _volume_ml(source)
    cap = target.capacity_ml or item.get("capacity_ml")
    if cap is not None and sample > FILL_LIMIT * float(cap):
        return block("physical", "phys.transfer_target", "args.target", f"~{sample:.0f} mL would fill {target_id} past 90 % of its {float(cap):.0f} mL", "transfer into a larger beaker")
    radius = item.get("radius_m")
    least = float(ctx.limits.get("probe_min_immersion_m", 0.01))
    if radius and sample * 1e-6 / (math.pi * float(radius) ** 2) < least:
        depth = sample * 1e-6 / (math.pi * float(radius) ** 2)
        return block("physical", "phys.transfer_target", "args.target", f"~{sample:.0f} mL would stand {depth * 100:.1f} cm deep in {target_id}, below the probe's {least * 100:.1f} cm",
                     "transfer into a narrower beaker")
    return None
