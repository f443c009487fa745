"""Ways round a block: what a scientist does when the gate (or a person, or the lab) says no.

For each rule code, the ways round it in the order a person at the bench would try them, each
built from the agent's state for this bench or None when the bench does not offer it (no spare
beaker that fits, no spare bottle, nobody to move a station):

==========================  =====================================================================
the block                   ways round it
==========================  =====================================================================
``phys.unlocated``          look again (observe); ask the person to move it into reach
``phys.reach``              ask the person to move the station (and its tube) into reach
``phys.overflow``           move the sample into a larger empty beaker (a pour into the sample)
``phys.immersion``          move the sample into a narrower empty beaker; add water until the
                            probe is immersed
``phys.reagent_left``       take the spare bottle; ask for a new bottle; use what is left
``proc.probe_dirty``        rinse the probe (clean it: fetch, rinse, put back)
``phys.balance_not_zeroed`` tare (with the target on the pan, the hand empty)
``phys.pour_off_balance``   put the target on the balance, then tare
``human.veto``              a smaller amount (the person's "at most N g", else half)
==========================  =====================================================================

A way is a list of skills; after it the task's own logic plans again from the new state (a
tube still holding its dose pours it; a titration refits to the new sample), so the blocked
action is never proposed again unchanged. The Strategist keeps the way that worked with the
rule it got round (its ``recovery``), and LabEvolver takes it before the gate would block.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable

from agents.policies.operator import OperatorContext
from agents.skills.labskill import action

#: Margin above the probe's immersion depth a recovery aims for, m.
DEPTH_MARGIN_M = 0.003
#: Share of a beaker's capacity below which the sample and its doses stay (the gate's 90 %).
FILL_LIMIT = 0.9
#: Room kept in a larger beaker for the doses still to come, g (the acid pH 3 needs, and some).
DOSE_ROOM_G = 15.0
#: Most water one tube carries, g (a 15 mL tube, 20 mL to its brim).
WATER_PER_TUBE_G = 12.0
#: A dose smaller than this is no use (what a tube pours at all), g.
LEAST_USEFUL_G = 0.1


@dataclass(frozen=True)
class Problem:
    """What went wrong: the rule code, the action it refused and the verdict or fault."""

    code: str
    action: dict[str, Any]
    exc: dict[str, Any] = field(default_factory=dict)

    @property
    def subject(self) -> str:
        """The object the refused action concerns (its target or object), or ""."""
        args = self.action.get("args", {}) if isinstance(self.action, dict) else {}
        return str(args.get("object") or args.get("target") or args.get("reagent") or "")

    @property
    def key(self) -> str:
        return f"{self.code}:{self.action.get('action') if isinstance(self.action, dict) else ''}:{self.subject}"


@dataclass(frozen=True)
class Way:
    """One way round a problem: its name and the skills (atomic or semantic) it takes."""

    name: str
    steps: list[tuple[str, dict[str, Any]]]
    #: A limit the task's planning must keep from now on: (action, what) -> g.
    cap: tuple[str, float] | None = None


Builder = Callable[[Problem, OperatorContext], "Way | None"]


# --------------------------------------------------------------------------- helpers


def _station_of(obj: str, inventory: dict[str, dict[str, Any]]) -> str | None:
    """The station ``obj`` is (or whose tube or reagent it is)."""
    item = inventory.get(obj, {})
    if item.get("kind") == "station":
        return obj
    for k, v in inventory.items():
        if v.get("kind") == "station" and (v.get("tube") == obj or v.get("reagent") == obj):
            return k
    return None


def _put_down(ctx: OperatorContext) -> list[tuple[str, dict[str, Any]]]:
    held = ctx.state.A.holding
    return [(f"put {held} back first", action("place", location="home"))] if held is not None else []


def _empty_beakers(ctx: OperatorContext) -> list[tuple[str, dict[str, Any]]]:
    """Empty, located beakers of the bench other than the sample's, with their sheet entries."""
    sample = ctx.state.sample_vessel()
    out = []
    for k, o in ctx.state.E.items():
        item = ctx.inventory.get(k, {})
        if k == sample or o.kind != "beaker" or (o.liquid_mass_g or 0.0) > 0.0 or o.contents not in ("empty", None):
            continue
        if o.pose is None or o.confidence < 0.5 or not item.get("capacity_ml") or not item.get("radius_m"):
            continue
        out.append((k, item))
    return sorted(out, key=lambda kv: float(kv[1]["capacity_ml"]))


def _depth_m(ml: float, radius_m: float) -> float:
    return ml * 1e-6 / (math.pi * radius_m**2)


def _sample_ml(ctx: OperatorContext) -> float:
    obj = ctx.state.obj(ctx.state.sample_vessel())
    return float(obj.liquid_mass_g or 0.0) if obj is not None else 0.0


# --------------------------------------------------------------------------- the ways


def look_again(p: Problem, ctx: OperatorContext) -> Way | None:
    return Way("observe", [("refresh the state from the camera", action("observe"))])


def ask_to_move_into_reach(p: Problem, ctx: OperatorContext) -> Way | None:
    station = _station_of(p.subject, ctx.inventory)
    if station is None:
        return None
    reason = f"{p.subject} is beyond the arm's reach or out of the camera's view ({p.code}); please put {station} back on its place"
    return Way("ask_to_move_into_reach", [*_put_down(ctx), (f"ask for help: move {station} into reach", action("request_assistance", request="move_into_reach", target=station, reason=reason[:300])),
                                          ("look where it stands now", action("observe"))])


def larger_vessel(p: Problem, ctx: OperatorContext) -> Way | None:
    if p.action.get("action") not in ("pour", "add_reagent") or p.subject != ctx.state.sample_vessel():
        return None
    need = _sample_ml(ctx) + float(p.action.get("args", {}).get("mass_g") or 0.0) + DOSE_ROOM_G
    least = float(ctx.limits.get("probe_min_immersion_m", 0.01)) + DEPTH_MARGIN_M
    for k, item in _empty_beakers(ctx):
        if FILL_LIMIT * float(item["capacity_ml"]) >= need and _depth_m(_sample_ml(ctx), float(item["radius_m"])) >= least:
            return Way("larger_vessel", [(f"move the sample into {k} (room for the doses)", {"action": "transfer_sample", "args": {"target": k}})])
    return None


def narrower_vessel(p: Problem, ctx: OperatorContext) -> Way | None:
    sample = _sample_ml(ctx)
    least = float(ctx.limits.get("probe_min_immersion_m", 0.01)) + DEPTH_MARGIN_M
    for k, item in sorted(_empty_beakers(ctx), key=lambda kv: float(kv[1]["radius_m"])):
        if _depth_m(sample, float(item["radius_m"])) >= least and FILL_LIMIT * float(item["capacity_ml"]) >= sample + DOSE_ROOM_G / 3:
            return Way("narrower_vessel", [(f"move the sample into {k} (deep enough for the probe)", {"action": "transfer_sample", "args": {"target": k}})])
    return None


def add_water(p: Problem, ctx: OperatorContext) -> Way | None:
    vessel = ctx.state.sample_vessel()
    item, obj = ctx.inventory.get(vessel, {}), ctx.state.obj(vessel)
    water = next((v for v in ctx.inventory.values() if v.get("kind") == "station" and v.get("reagent") == "water"), None)
    if water is None or obj is None or not item.get("radius_m") or not item.get("capacity_ml"):
        return None
    least = float(ctx.limits.get("probe_min_immersion_m", 0.01)) + DEPTH_MARGIN_M
    grams = least * math.pi * float(item["radius_m"]) ** 2 * 1e6 - _sample_ml(ctx)
    if grams <= 0 or _sample_ml(ctx) + grams > FILL_LIMIT * float(item["capacity_ml"]):
        return None
    steps = []
    for i in range(math.ceil(grams / WATER_PER_TUBE_G)):
        g = round(min(WATER_PER_TUBE_G, grams - i * WATER_PER_TUBE_G), 3)
        steps.append((f"add {g:.1f} g water so the probe is immersed", {"action": "add_reagent", "args": {"reagent": "water", "mass_g": g, "target": vessel}}))
    return Way("add_water", steps)


def spare_bottle(p: Problem, ctx: OperatorContext) -> Way | None:
    station = _station_of(str(p.action.get("args", {}).get("reagent") or p.subject), ctx.inventory)
    if station is None or not any(v.get("kind") == "spare_bottle" and v.get("station") == station and float(v.get("stock_ml") or 0) > 0 for v in ctx.inventory.values()):
        return None
    return Way("spare_bottle", [*_put_down(ctx), (f"put the spare bottle on {station}", action("swap_bottle", target=station))])


def ask_for_a_new_bottle(p: Problem, ctx: OperatorContext) -> Way | None:
    station = _station_of(str(p.action.get("args", {}).get("reagent") or p.subject), ctx.inventory)
    if station is None:
        return None
    reason = f"the {ctx.inventory[station].get('reagent')} bottle on {station} is nearly empty ({p.code}); please put a full one on it"
    return Way("ask_for_a_new_bottle", [*_put_down(ctx), (f"ask for help: a new bottle on {station}", action("request_assistance", request="replace_bottle", target=station, reason=reason[:300]))])


def use_what_is_left(p: Problem, ctx: OperatorContext) -> Way | None:
    reagent = str(p.action.get("args", {}).get("reagent") or "")
    station = _station_of(reagent, ctx.inventory)
    if station is None or ctx.inventory[station].get("stock_ml") is None:
        return None
    left = float(ctx.inventory[station]["stock_ml"]) - ctx.state.dispensed_g.get(reagent, 0.0) - 0.05
    return Way("use_what_is_left", [], cap=(reagent, round(left, 3))) if left >= LEAST_USEFUL_G else None


def rinse_probe(p: Problem, ctx: OperatorContext) -> Way | None:
    if ctx.state.A.holding == "probe":
        return Way("rinse", [("rinse the probe", action("rinse"))])
    return Way("clean_probe", [("clean the probe", {"action": "clean_probe", "args": {}})])


def stir_first(p: Problem, ctx: OperatorContext) -> Way | None:
    target = p.subject or ctx.state.sample_vessel()
    return Way("stir", [("stir before measuring", {"action": "measure_solution", "args": {"target": target, "quantities": ["ph", "ec"]}})])


def tare(p: Problem, ctx: OperatorContext) -> Way | None:
    return Way("tare", [*_put_down(ctx), ("zero the balance with the target on its pan", action("tare"))])


def onto_balance(p: Problem, ctx: OperatorContext) -> Way | None:
    from agents.skills.placement import spot_on

    target = p.subject
    obj = ctx.state.obj(target)
    if obj is None or obj.kind != "beaker" or obj.location == "balance":
        return None
    at = spot_on("balance", target, ctx.state, ctx.inventory, ctx.limits, ignore=(ctx.state.A.holding or "",))
    if at is None:
        return None
    return Way("onto_balance", [*_put_down(ctx), (f"take {target}", action("grasp", object=target)), (f"put {target} on the balance", action("place", location="balance", at=at)),
                                ("zero the balance with it on the pan", action("tare"))])


def put_down(p: Problem, ctx: OperatorContext) -> Way | None:
    steps = _put_down(ctx)
    return Way("put_down", steps) if steps else None


def smaller_amount(p: Problem, ctx: OperatorContext) -> Way | None:
    """A person refused an amount: what they said it may be at most, else half of it."""
    args = p.action.get("args", {}) if isinstance(p.action, dict) else {}
    amount = args.get("mass_g")
    if not isinstance(amount, (int, float)) or isinstance(amount, bool):
        return None
    said = re.search(r"(?:at most|no more than|max(?:imum)?|less than|below|up to)\s*([0-9]+(?:\.[0-9]+)?)\s*g", str(p.exc.get("message") or ""), re.IGNORECASE)
    limit = float(said.group(1)) if said else float(amount) / 2
    limit = min(limit, float(amount) * 0.95)
    held = ctx.state.obj(ctx.state.A.holding or "")
    # A pour from a tube is that reagent's dose; a pour of a liquid is the target's.
    reagent = args.get("reagent") or (held.reagent if held is not None and held.kind == "tube" and p.action.get("action") == "pour" else None)
    what = str(reagent or args.get("target") or p.action.get("action"))
    return Way("smaller_amount", _put_down(ctx) if p.action.get("action") == "dispense" else [], cap=(what, round(limit, 3))) if limit >= LEAST_USEFUL_G else None


#: Rule (or fault) code -> the ways round it, in the order they are tried.
WAYS: dict[str, tuple[Builder, ...]] = {
    "phys.unlocated": (look_again, ask_to_move_into_reach),
    "phys.grasp_pose": (look_again,),
    "grasp.missed": (look_again,),
    "object.dropped": (look_again,),
    "phys.reach": (ask_to_move_into_reach,),
    "motion.unreachable": (ask_to_move_into_reach,),
    "phys.overflow": (larger_vessel,),
    "phys.immersion": (narrower_vessel, add_water),
    "meter.not_immersed": (narrower_vessel, add_water),
    "phys.reagent_left": (spare_bottle, ask_for_a_new_bottle, use_what_is_left),
    "proc.probe_dirty": (rinse_probe,),
    "proc.unstirred": (stir_first,),
    "phys.balance_not_zeroed": (tare,),
    "phys.pour_off_balance": (onto_balance,),
    "proc.tare_hand_full": (put_down,),
    "proc.swap_hand_full": (put_down,),
    "proc.hands_full": (put_down,),
    "proc.wrong_tool": (put_down,),
    "proc.wrong_station": (put_down,),
    "human.veto": (smaller_amount,),
}

#: Codes that mean the way being tried failed (its request was declined, its spare is gone):
#: the problem it was for is still there, and the next way round it is tried.
WAY_FAILED = frozenset({"assist.cannot", "assist.unsupported", "assist.no_place", "proc.assist_declined", "swap.no_spare", "proc.no_spare_bottle",
                        "phys.transfer_target", "phys.assist_not_needed"})

#: The recovery an action of a trajectory says was taken, when no tag names it (another policy's
#: trajectory): the skill that is a way round by itself.
WAY_OF_ACTION = {"swap_bottle": "spare_bottle", "tare": "tare", "rinse": "rinse", "clean_probe": "clean_probe", "observe": "observe", "transfer_sample": "larger_vessel"}


def ways_for(code: str) -> tuple[Builder, ...]:
    """The ways round ``code`` (none for a code nobody wrote a way for)."""
    return WAYS.get(code, ())


#: A way's name (what a safety record keeps) -> the builder that makes it.
BY_NAME: dict[str, Builder] = {
    "observe": look_again, "ask_to_move_into_reach": ask_to_move_into_reach, "larger_vessel": larger_vessel, "narrower_vessel": narrower_vessel,
    "add_water": add_water, "spare_bottle": spare_bottle, "ask_for_a_new_bottle": ask_for_a_new_bottle, "use_what_is_left": use_what_is_left,
    "rinse": rinse_probe, "clean_probe": rinse_probe, "stir": stir_first, "tare": tare, "onto_balance": onto_balance, "put_down": put_down,
    "smaller_amount": smaller_amount,
}


def way_named(name: str) -> Builder | None:
    """The builder of the way called ``name`` (a safety record names the one that worked)."""
    return BY_NAME.get(name)
