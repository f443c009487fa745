"""The hierarchical lab state s_t = (A_t, E_t, O_t) that the Observer keeps.

Everything here comes from the camera, the instruments and the agent's own records. Values the
agent has not measured are None, never guessed silently.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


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


@dataclass
class LabState:
    """s_t. Copied, never mutated in place by the update rule (see Observer.update)."""

    A: Embodiment = field(default_factory=Embodiment)
    E: dict[str, LabObject] = field(default_factory=dict)
    O: Observations = field(default_factory=Observations)
    t_lab: float = 0.0
    # Progress the agent keeps about its own work: additions that arrived (by the balance),
    # every pour tried (requested vs delivered), readings taken.
    additions: list[dict[str, Any]] = field(default_factory=list)
    readings: list[dict[str, Any]] = field(default_factory=list)
    pours: list[dict[str, Any]] = field(default_factory=list)
    dispensed_g: dict[str, float] = field(default_factory=dict)  # per reagent, from its bottle

    def copy(self) -> "LabState":
        return copy.deepcopy(self)

    def obj(self, object_id: str) -> LabObject | None:
        return self.E.get(object_id)

    def to_dict(self) -> dict[str, Any]:
        return {
            "A": asdict(self.A),
            "E": {k: v.to_dict() for k, v in self.E.items()},
            "O": asdict(self.O),
            "t_lab": self.t_lab,
            "additions": list(self.additions),
            "readings": list(self.readings),
            "pours": list(self.pours),
            "dispensed_g": dict(self.dispensed_g),
        }

    def features(self) -> dict[str, float | str]:
        """State features for state-paired retrieval (what the agent measured, nothing else)."""
        feats: dict[str, float | str] = {}
        if self.readings:
            first = self.readings[0]
            if first.get("ph") is not None:
                feats["initial_ph"] = float(first["ph"])
            if first.get("ec_us_cm") is not None:
                feats["initial_ec_us_cm"] = float(first["ec_us_cm"])
            last = self.readings[-1]
            if last.get("ph") is not None:
                feats["current_ph"] = float(last["ph"])
        return feats


def state_fingerprint(state: LabState) -> str:
    """A short hash of what the safety gate reasons on (gripper, objects, progress, balance).

    Two states with the same fingerprint get the same verdict for any action; noise below what
    the gate can tell apart (sub-mm pose jitter, 0.1 g of balance noise) does not change it.
    """
    import hashlib
    import json

    def r(v: Any, nd: int) -> Any:
        return None if v is None else round(float(v), nd)

    objs = {
        k: [None if o.pose is None else [r(x, 3) for x in o.pose[:3]], r(o.confidence, 2), r(o.liquid_mass_g, 2), o.stirred_since_addition, o.clean, o.last_in, o.location]
        for k, o in sorted(state.E.items())
    }
    key = {
        "A": [state.A.holding, state.A.gripper],
        "E": objs,
        "n": [len(state.additions), len(state.readings), len(state.pours)],
        "dispensed": {k: r(v, 3) for k, v in sorted(state.dispensed_g.items())},
        "balance": r(state.O.balance_g, 1),
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
