"""The hierarchical lab state s_t = (A_t, E_t, O_t) that the Observer keeps.

Everything here comes from the camera, the instruments and the agent's own records. Values the
agent has not measured are None, never guessed silently.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any


@dataclass
class Embodiment:
    """A_t: the arm as its own encoders and gripper report it."""

    tool_pose: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.45, 1.0, 0.0, 0.0, 0.0])
    gripper: str = "open"  # "open" | "closed"
    holding: str | None = None
    interacting_with: str | None = None


@dataclass
class LabObject:
    """One object in E_t, as the agent believes it to be."""

    id: str
    kind: str  # beaker | tube | station | probe | rod | rinse_cup
    pose: list[float] | None = None  # [x, y, z, qw, qx, qy, qz] in the robot base frame
    confidence: float = 0.0  # from the Observer's detection, 0..1
    capacity_ml: float | None = None
    reagent: str | None = None
    label_molar: float | None = None
    liquid_mass_g: float | None = None  # from the balance, or the agent's own bookkeeping
    last_ph: float | None = None
    last_ec_us_cm: float | None = None
    stirred_since_addition: bool = True
    clean: bool = True  # the probe: rinsed since it was last in a solution
    last_in: str | None = None  # the probe: the vessel it was last immersed in
    location: str | None = None  # where it stands: "rack", "holder", "balance", "gripper"
    contents: str | None = None  # a beaker: "sample", "empty", a liquid's name (the sheet, then transfers)

    def to_dict(self) -> dict[str, Any]:
        # asdict's generic recursion, field by field, was ~1/3 of the trial loop's own time
        # (the gate's fingerprint turns every object into a dict at every check); the fields
        # are scalars and one pose list, so a copy of that list is all the depth it needs.
        d = {name: getattr(self, name) for name in _OBJECT_FIELDS}
        if self.pose is not None:
            d["pose"] = list(self.pose)
        return d


_OBJECT_FIELDS = tuple(f.name for f in fields(LabObject))


@dataclass
class Observations:
    """O_t: the latest readings and feedback."""

    balance_g: float | None = None
    balance_stable: bool = False
    ph: float | None = None
    ec_us_cm: float | None = None
    last_feedback: dict[str, Any] = field(default_factory=dict)
    last_fault: str | None = None
    frame_t_lab: float | None = None
    #: The balance reads zero for what stands on its pan: it read ~0 g at the start or was tared
    #: since, and nothing was put on or taken off the pan after (None: not known).
    balance_zeroed: bool | None = None


@dataclass(frozen=True)
class Reading:
    """One measurement of a vessel, and how many additions it came after.

    ``after_additions`` is what tells a reading of the current solution from a stale one: a
    reading is current while no addition arrived after it (``is_current``).
    """

    ph: float | None = None
    ec_us_cm: float | None = None  # uS/cm
    after_additions: int = 0
    target: str | None = None
    settled: bool | None = None
    t_lab: float = 0.0  # s

    def is_current(self, additions: int) -> bool:
        """Whether this reading was taken after the last of ``additions`` additions."""
        return self.after_additions == additions

    def to_dict(self) -> dict[str, Any]:
        return {"target": self.target, "ph": self.ph, "ec_us_cm": self.ec_us_cm, "settled": self.settled, "t_lab": self.t_lab, "after_additions": self.after_additions}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Reading":
        return cls(ph=d.get("ph"), ec_us_cm=d.get("ec_us_cm"), after_additions=int(d.get("after_additions") or 0), target=d.get("target"),
                   settled=d.get("settled"), t_lab=float(d.get("t_lab") or 0.0))


@dataclass(frozen=True)
class Addition:
    """Reagent that arrived in the sample, by the balance (``mass_g``), and what was asked."""

    reagent: str
    mass_g: float  # g that arrived
    requested_g: float | None = None  # g the pour asked for
    t_lab: float = 0.0  # s

    def to_dict(self) -> dict[str, Any]:
        return {"reagent": self.reagent, "mass_g": self.mass_g, "requested_g": self.requested_g, "t_lab": self.t_lab}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Addition":
        req = d.get("requested_g")
        return cls(reagent=str(d["reagent"]), mass_g=float(d["mass_g"]), requested_g=None if req is None else float(req), t_lab=float(d.get("t_lab") or 0.0))


def doses(additions: list[Addition]) -> dict[str, float]:
    """Cumulative grams per reagent that arrived in ``additions``."""
    out: dict[str, float] = {}
    for a in additions:
        out[a.reagent] = out.get(a.reagent, 0.0) + float(a.mass_g)
    return out


@dataclass
class LabState:
    """s_t. Copied, never mutated in place by the update rule (see Observer.update)."""

    A: Embodiment = field(default_factory=Embodiment)
    E: dict[str, LabObject] = field(default_factory=dict)
    O: Observations = field(default_factory=Observations)
    t_lab: float = 0.0
    # Progress the agent keeps about its own work: additions that arrived (by the balance),
    # every pour tried (requested vs delivered), readings taken.
    additions: list[Addition] = field(default_factory=list)
    readings: list[Reading] = field(default_factory=list)
    pours: list[dict[str, Any]] = field(default_factory=list)
    dispensed_g: dict[str, float] = field(default_factory=dict)  # per reagent, from its bottle
    #: Requests for assistance answered "cannot" in this trial ("request:target").
    declined: list[str] = field(default_factory=list)

    def copy(self) -> "LabState":
        return copy.deepcopy(self)

    def obj(self, object_id: str) -> LabObject | None:
        return self.E.get(object_id)

    def sample_vessel(self) -> str:
        """The vessel that holds the sample now: the one noted so (after a transfer, the one it
        went into), else ``beaker``."""
        return next((k for k, o in self.E.items() if o.contents == "sample"), "beaker")

    def current_reading(self) -> Reading | None:
        """The last reading, if no addition arrived after it."""
        if self.readings and self.readings[-1].is_current(len(self.additions)):
            return self.readings[-1]
        return None

    def to_dict(self) -> dict[str, Any]:
        return {
            "A": asdict(self.A),
            "E": {k: v.to_dict() for k, v in self.E.items()},
            "O": asdict(self.O),
            "t_lab": self.t_lab,
            "additions": [a.to_dict() for a in self.additions],
            "readings": [r.to_dict() for r in self.readings],
            "pours": [dict(p) for p in self.pours],
            "dispensed_g": dict(self.dispensed_g),
            "declined": list(self.declined),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "LabState":
        """The inverse of ``to_dict`` (a recorded ``state`` event back into a state)."""
        obj_fields = {f.name for f in fields(LabObject)}
        return cls(
            A=Embodiment(**d.get("A", {})),
            E={k: LabObject(**{f: v for f, v in o.items() if f in obj_fields}) for k, o in d.get("E", {}).items()},
            O=Observations(**d.get("O", {})),
            t_lab=float(d.get("t_lab", 0.0)),
            additions=[Addition.from_dict(a) for a in d.get("additions", [])],
            readings=[Reading.from_dict(r) for r in d.get("readings", [])],
            pours=[dict(p) for p in d.get("pours", [])],
            dispensed_g={k: float(v) for k, v in d.get("dispensed_g", {}).items()},
            declined=[str(x) for x in d.get("declined", [])],
        )

    def features(self) -> dict[str, float | str]:
        """State features for state-paired retrieval (what the agent measured, nothing else)."""
        feats: dict[str, float | str] = {}
        if self.readings:
            first = self.readings[0]
            if first.ph is not None:
                feats["initial_ph"] = float(first.ph)
            if first.ec_us_cm is not None:
                feats["initial_ec_us_cm"] = float(first.ec_us_cm)
            last = self.readings[-1]
            if last.ph is not None:
                feats["current_ph"] = float(last.ph)
        return feats


def state_fingerprint(state: LabState) -> str:
    """A short hash of everything the safety gate reads (arm, objects, progress, balance).

    Two states with the same fingerprint get the same verdict for any action. The values go in
    exactly, unrounded: the gate compares them with thresholds (a confidence of 0.5, a mass held
    + 0.05 g, the balance's capacity), and any rounding would merge two states on either side of
    one (0.504 and 0.496 rounded to 0.50: located and not located). A state that moved at all
    is therefore gated again before dispatch, which costs one gate check.
    """
    key = {
        "A": [state.A.holding, state.A.gripper, state.A.interacting_with, state.A.tool_pose],
        "E": {k: o.to_dict() for k, o in sorted(state.E.items())},
        "n": [len(state.additions), len(state.readings), len(state.pours)],
        "dispensed": dict(sorted(state.dispensed_g.items())),
        "balance": [state.O.balance_g, state.O.balance_stable],
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=repr).encode()).hexdigest()[:16]
