"""LabSkill: the action interface in three levels (atomic, tool, semantic).

Every action on the wire is ``{"action": "<type>", "args": {...}}``. Each skill has a JSON
schema for its arguments and a one-line description; the gate's interface layer validates
against the schema, the LLM policy turns the schemas into tool definitions, and
``labconsole skills --json`` prints them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

Level = Literal["atomic", "tool", "semantic"]

#: PD gain of the pour that moves a whole sample, rad/s per g: the error is the whole sample, so
#: the gain that pours 20 g (0.02) would tip 90 g at the wrist's full speed.
TRANSFER_KP = 0.005
#: Physical jobs a person at the bench can be asked for (``request_assistance``); the lab
#: carries out those its bench supports.
ASSIST_REQUESTS = ("move_into_reach", "replace_bottle")

_POSE = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3, "description": "x, y, z in the robot base frame, m"}
_OBJECT = {"type": "string", "minLength": 1, "maxLength": 64}


@dataclass(frozen=True)
class SkillSpec:
    name: str
    level: Level
    description: str
    args_schema: dict[str, Any]
    lab_time_hint_s: float  # typical lab time, for planning and the console

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "level": self.level,
            "description": self.description,
            "schema": self.args_schema,
            "lab_time_hint_s": self.lab_time_hint_s,
        }


def _args(properties: dict[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": properties,
        "required": required if required is not None else list(properties),
        "additionalProperties": False,
    }


ATOMIC: tuple[SkillSpec, ...] = (
    SkillSpec("move_to", "atomic", "Move the tool centre point above a named object.", _args({"target": _OBJECT, "at": _POSE}, ["target"]), 2.0),
    SkillSpec(
        "grasp",
        "atomic",
        "Close the gripper on an object at its observed grasp point, each finger pressing with force_n (N; the gripper's default without it); the grasp holds by the pads' friction, so the force must carry the object's mass.",
        _args({"object": _OBJECT, "at": _POSE, "force_n": {"type": "number", "exclusiveMinimum": 0, "maximum": 70}}, ["object"]),
        3.0,
    ),
    SkillSpec("place", "atomic", "Put the held object down at a location ('home' returns it to its rack or holder).", _args({"location": _OBJECT, "at": _POSE}, ["location"]), 3.0),
    SkillSpec("dispense", "atomic", "Dispense a reagent from its station's bottle-top dispenser into the held tube.", _args({"reagent": _OBJECT, "mass_g": {"type": "number", "exclusiveMinimum": 0, "maximum": 15}}), 4.0),
    SkillSpec(
        "pour",
        "atomic",
        "Pour from the held vessel into a target, closing the loop on the balance (PD on wrist tilt velocity).",
        _args(
            {
                "target": _OBJECT,
                "mass_g": {"type": "number", "exclusiveMinimum": 0, "maximum": 500},
                "kp": {"type": "number", "minimum": 0, "maximum": 50},
                "kd": {"type": "number", "minimum": 0, "maximum": 50},
                "pre_stop_g": {"type": "number", "minimum": 0, "maximum": 50},
                # Tilt reached at full speed before the PD takes over (below the tilt at which
                # the liquid was seen to start flowing), rad.
                "approach_tilt_rad": {"type": "number", "minimum": 0, "maximum": 2.0},
                # Adaptive PD: the skill re-places the PD's poles online on the flow gain it
                # fits to the balance (kp, kd are its start).
                "adapt": {"type": "boolean"},
                # Hold just below the flow threshold after the stop so the lip film drips in, s.
                "drain_s": {"type": "number", "minimum": 0, "maximum": 1.5},
            },
            ["target", "mass_g"],
        ),
        10.0,
    ),
    SkillSpec("stir", "atomic", "Stir a vessel's contents with the held stirring rod.", _args({"target": _OBJECT, "duration_s": {"type": "number", "minimum": 1, "maximum": 600}}), 30.0),
    SkillSpec(
        "measure",
        "atomic",
        "Immerse the held water-quality probe in a vessel and read it once the electrode settles.",
        _args({"target": _OBJECT, "quantities": {"type": "array", "items": {"enum": ["ph", "ec"]}, "minItems": 1, "uniqueItems": True}}),
        25.0,
    ),
    SkillSpec("rinse", "atomic", "Rinse the held probe in the rinse cup (removes carry-over).", _args({}), 8.0),
    SkillSpec("tare", "atomic", "Tare the balance.", _args({}), 2.0),
    SkillSpec("observe", "atomic", "Take a fresh camera frame and instrument readings.", _args({}), 0.5),
    SkillSpec("wait", "atomic", "Let lab time pass (settling, reaction).", _args({"duration_s": {"type": "number", "minimum": 0.1, "maximum": 600}}), 5.0),
    SkillSpec("finish", "atomic", "End the trial with a report of what was achieved.", _args({"report": {"type": "string", "maxLength": 2000}}), 0.0),
    SkillSpec("swap_bottle", "atomic", "Put the shelf's spare bottle of a station's reagent on that station (an empty bottle replaced); needs an empty hand.",
              _args({"target": _OBJECT}), 40.0),
    SkillSpec(
        "request_assistance",
        "atomic",
        "Ask the person at the bench for a physical job the robot cannot do (move a station into reach, replace a bottle), with the reason; "
        "they answer done or cannot.",
        _args({"request": {"enum": list(ASSIST_REQUESTS)}, "target": _OBJECT, "reason": {"type": "string", "minLength": 8, "maxLength": 300}},
              ["request", "target", "reason"]),
        120.0,
    ),
)

TOOLS: tuple[SkillSpec, ...] = (
    SkillSpec(
        "dose_calculator",
        "tool",
        "Grams of a reagent that take the sample to a target pH (acid, base) or EC (salt), from the agent's own chemistry model fitted to this trial's readings.",
        _args(
            {
                "reagent": _OBJECT,
                "target_ph": {"type": "number", "minimum": 0, "maximum": 14},
                "target_ec_us_cm": {"type": "number", "minimum": 0, "maximum": 200000},
            },
            ["reagent"],
        ),
        0.0,
    ),
    SkillSpec("records", "tool", "Look up this trial's additions, pours, readings and notes so far.", _args({}), 0.0),
    SkillSpec("note", "tool", "Write a note to the trial's record (kept with the experience).", _args({"text": {"type": "string", "maxLength": 1000}}), 0.0),
)

SEMANTIC: tuple[SkillSpec, ...] = (
    SkillSpec(
        "transfer_sample",
        "semantic",
        "Move the sample into another (empty) beaker: lift the sample's beaker off the balance, pour all of it into the target, put the empty "
        "beaker on the bench, set the target on the balance and tare (a larger beaker for room, a narrower one so the probe is immersed).",
        _args({"target": _OBJECT}),
        60.0,
    ),
    SkillSpec("clean_probe", "semantic", "Fetch the probe, rinse it in the rinse cup and put it back (carry-over from another solution).", _args({}), 14.0),
    SkillSpec(
        "add_reagent",
        "semantic",
        "Fetch a reagent's tube, dispense the mass, pour it into the target and put the tube back.",
        _args({"reagent": _OBJECT, "mass_g": {"type": "number", "exclusiveMinimum": 0, "maximum": 15}, "target": _OBJECT}),
        22.0,
    ),
    SkillSpec(
        "measure_solution",
        "semantic",
        "Stir the target, then measure it with the probe and rinse the probe.",
        _args({"target": _OBJECT, "quantities": {"type": "array", "items": {"enum": ["ph", "ec"]}, "minItems": 1, "uniqueItems": True}}),
        75.0,
    ),
)

ALL_SKILLS: dict[str, SkillSpec] = {s.name: s for s in (*ATOMIC, *TOOLS, *SEMANTIC)}
ATOMIC_NAMES = frozenset(s.name for s in ATOMIC)


#: Vessels are poured from, so their grasp must also hold them tilted about the pinch axis.
TILTED_KINDS = ("tube", "beaker")
#: The planner closes with this many times the force the gripper's datasheet says the load needs.
GRIP_MARGIN = 2.0
#: Below this a grip is a touch: the planner never closes with less, N.
MIN_GRIP_FORCE_N = 5.0


def grip_force_needed_n(mass_g: float, kind: str, height_m: float | None, gripper: dict[str, Any]) -> float:
    """Each pad's force (N) that holds ``mass_g`` by the datasheet's friction, no margin.

    Two loads: the weight with a carry's accelerations, shared by two pads' friction
    (``m g (1 + a) / (2 mu)``), and, for a vessel, its weight's turn about the pinch axis when it
    is tilted to pour, ``m g d``, with ``d`` from the grasp point to the vessel's middle, against
    the two pads' torsional lever (``m g d / (2 lever)``). The larger one.
    """
    g = 9.81
    kg = max(float(mass_g), 0.0) / 1000.0
    linear = kg * g * (1.0 + float(gripper.get("carry_accel_g", 0.5))) / (2.0 * float(gripper["pad_friction"]))
    if kind not in TILTED_KINDS or not height_m:
        return linear
    lever = max(float(height_m) / 2.0 - float(gripper.get("grasp_below_top_m", 0.01)), 0.0)
    return max(linear, kg * g * lever / (2.0 * float(gripper["pad_torsion_m"])))


def planned_grip_force_n(mass_g: float, kind: str, height_m: float | None, gripper: dict[str, Any]) -> float:
    """The force the planner closes with: ``GRIP_MARGIN`` times what the load needs, at least
    ``MIN_GRIP_FORCE_N``, at most the gripper's continuous force; N, to 0.1 N."""
    need = GRIP_MARGIN * grip_force_needed_n(mass_g, kind, height_m, gripper)
    return round(min(max(need, MIN_GRIP_FORCE_N), float(gripper.get("max_force_n", 70.0))), 1)


def believed_mass_g(obj: Any, item: dict[str, Any]) -> float | None:
    """What the agent believes ``obj`` weighs, g: its tare from the inventory sheet and the
    liquid the agent's state says it holds (a vessel of unknown contents counts as full to its
    capacity, at ~1 g/mL). None when the sheet gives no tare."""
    tare = item.get("mass_g")
    if tare is None:
        return None
    liquid = getattr(obj, "liquid_mass_g", None)
    if liquid is None and item.get("kind") in TILTED_KINDS:
        liquid = float(item.get("capacity_ml") or 0.0)
    return float(tare) + float(liquid or 0.0)


#: What a grasp that failed (its check after closing), slipped in the hand or dropped its object
#: reports: each one a ``grasp`` event on the trial's stream.
GRASP_FAULTS = {"grasp.missed": "missed", "grasp.blocked": "blocked", "grasp.one_finger": "one_finger", "grasp.slipped": "slipped", "object.dropped": "dropped"}
#: Of those, the ones of a hold that let go: the grip was too weak for that object.
GRIP_LOST_FAULTS = ("grasp.slipped", "object.dropped")


def grasp_failed(fault: str | None) -> bool:
    """Whether a dispatch fault is a grasp's: a failed check, a slip or a drop."""
    return fault in GRASP_FAULTS


def grasp_event(act: dict[str, Any], fault: str, message: str, feedback: dict[str, Any]) -> dict[str, Any]:
    """The ``grasp`` event's payload: what the hand reported, for the console, the recording
    and the experience the recovery learns from (docs/contracts.md)."""
    args = act.get("args", {}) if isinstance(act.get("args"), dict) else {}
    check = feedback.get("grasp_check") or {}
    obj = feedback.get("dropped") or feedback.get("slipped") or args.get("object") or feedback.get("holding")
    return {
        "outcome": GRASP_FAULTS[fault], "fault": fault, "object": obj, "during": act.get("action"), "message": message,
        "force_n": args.get("force_n", feedback.get("grip_force_n")),
        "opening_m": feedback.get("opening_m", check.get("opening_m", feedback.get("gripper_opening_m"))),
        "expected_m": check.get("expected_m"), "slip_mm": feedback.get("slip_mm"), "turned_deg": feedback.get("turned_deg"),
        "holding": feedback.get("holding"),
    }


def action(name: str, **args: Any) -> dict[str, Any]:
    """Build a wire action."""
    return {"action": name, "args": args}


def tube_for(reagent: str, inventory: dict[str, dict[str, Any]]) -> str | None:
    """The tube that belongs to the station holding ``reagent`` (from the inventory sheet)."""
    for item in inventory.values():
        if item.get("kind") == "station" and item.get("reagent") == reagent:
            return item.get("tube")
    return None


def expand(act: dict[str, Any], inventory: dict[str, dict[str, Any]], state: Any = None, limits: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Expand a semantic skill into the atomic actions it composes (atomic: itself).

    Each atomic action of the expansion is gated and dispatched on its own, so a semantic
    skill can never smuggle an unsafe step past the gate. With the agent's ``state`` the
    expansion fits what is already so: a tube already in the hand is not grasped again, and
    liquid left in the tube from a pour that did not arrive is used before dispensing more.
    With the robot's ``limits`` too, a step that puts a vessel down says where (``at``).
    """
    name, args = act.get("action"), act.get("args", {})
    held = getattr(getattr(state, "A", None), "holding", None)
    if name == "add_reagent":
        tube = tube_for(args["reagent"], inventory)
        if tube is None:
            # Let the gate's interface layer name the problem: an unknown reagent.
            return [action("dispense", reagent=args["reagent"], mass_g=args["mass_g"])]
        steps: list[dict[str, Any]] = []
        if held is not None and held != tube:
            steps.append(action("place", location="home"))
        if held != tube:
            steps.append(action("grasp", object=tube))
        residual = 0.0
        if state is not None and tube in state.E:
            residual = float(state.E[tube].liquid_mass_g or 0.0)
        top_up = round(float(args["mass_g"]) - residual, 4)
        if top_up > 0.005:
            steps.append(action("dispense", reagent=args["reagent"], mass_g=top_up))
        steps += [
            action("pour", target=args["target"], mass_g=args["mass_g"], kp=2.0, kd=0.2, pre_stop_g=0.0),
            action("place", location="home"),
        ]
        return steps
    if name == "transfer_sample":
        return _transfer_steps(args, inventory, state, held, limits or {})
    if name == "clean_probe":
        steps = [action("place", location="home")] if held not in (None, "probe") else []
        return steps + ([action("grasp", object="probe")] if held != "probe" else []) + [action("rinse"), action("place", location="home")]
    if name == "measure_solution":
        steps = [action("place", location="home")] if held is not None and held not in ("rod",) else []
        if held != "rod":
            steps.append(action("grasp", object="rod"))
        return steps + [
            action("stir", target=args["target"], duration_s=20.0),
            action("place", location="home"),
            action("grasp", object="probe"),
            action("measure", target=args["target"], quantities=list(args["quantities"])),
            action("rinse"),
            action("place", location="home"),
        ]
    return [act]


def _transfer_steps(args: dict[str, Any], inventory: dict[str, dict[str, Any]], state: Any, held: str | None, limits: dict[str, Any]) -> list[dict[str, Any]]:
    """The atomic steps of ``transfer_sample``: the sample's vessel (the state's, else the
    beaker) set aside on the bench where a vessel is poured from, the empty target on the
    balance and tared, the sample poured into it whole (the balance weighs it), the emptied
    vessel put where the target stood. Without a state or limits the places carry no ``at``."""
    from agents.skills.placement import POUR_SOURCE_SPOT, spot_on

    source = state.sample_vessel() if state is not None else "beaker"
    obj = state.obj(source) if state is not None else None
    held_g = float(obj.liquid_mass_g) if obj is not None and obj.liquid_mass_g else 0.0
    steps: list[dict[str, Any]] = [action("place", location="home")] if held not in (None, source) else []
    target = args["target"]
    aside = spot_on("bench", source, state, inventory, limits, near=POUR_SOURCE_SPOT) if state is not None else None
    onto = spot_on("balance", target, state, inventory, limits, ignore=(source,)) if state is not None else None
    put_aside = action("place", location="bench", **({"at": aside} if aside else {}))
    # Afterwards the emptied vessel goes where the target stood: the pouring spot is in the way
    # of the pours that follow.
    where = state.obj(target) if state is not None else None
    vacated = spot_on("bench", source, state, inventory, limits, near=tuple(where.pose[:2]), ignore=(target,)) if where is not None and where.pose else None
    put_back = action("place", location="bench", **({"at": vacated} if vacated else {}))
    if held != source:
        steps.append(action("grasp", object=source))
    steps += [put_aside, action("grasp", object=target), action("place", location="balance", **({"at": onto} if onto else {})),
              action("tare"),
              action("grasp", object=source),
              # All of it: the pour runs to the end of the source (the balance weighs what arrived),
              # gently: a full beaker tipped fast surges past the target's lip.
              action("pour", target=target, mass_g=round(max(held_g, 0.01), 3), kp=TRANSFER_KP, kd=0.05, pre_stop_g=0.0), put_back]
    return steps


def tool_definitions(names: list[str] | None = None) -> list[dict[str, Any]]:
    """OpenAI-style function tools, one per skill (``names`` restricts and orders them)."""
    specs = [ALL_SKILLS[n] for n in names] if names is not None else list(ALL_SKILLS.values())
    return [{"type": "function", "function": {"name": s.name, "description": s.description, "parameters": s.args_schema}} for s in specs]


def catalogue_listing() -> list[dict[str, Any]]:
    """Every skill with its level and schema (``labconsole skills --json``)."""
    return [s.to_dict() for s in ALL_SKILLS.values()]
