"""Observer: builds s_0 from the RGB-D camera and updates s_t from action feedback.

``s_{t+1} = U(s_t, a_t, y_{t+1})`` is transactional: the update works on a copy, and a faulted
action changes nothing but the record of the fault (a half-applied state would have the agent
believe a pour happened that did not).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.catalogue import DEFAULT_CATALOGUE
from agents.lab_interface import RGBDFrame, SensorReadings
from agents.perception import Appearance, detect
from agents.state import LabObject, LabState


class Observer:
    def __init__(self, inventory: list[dict[str, Any]], catalogue: dict[str, Appearance] | None = None, sample_ml: float = 50.0):
        self.inventory = {item["id"]: item for item in inventory}
        self.catalogue = catalogue or DEFAULT_CATALOGUE
        self.sample_ml = sample_ml

    # ------------------------------------------------------------------ s_0 from the camera

    def initial_state(self, frame: RGBDFrame, readings: SensorReadings, tool_pose: list[float] | None = None) -> LabState:
        state = LabState()
        for obj_id, item in self.inventory.items():
            state.E[obj_id] = LabObject(
                id=obj_id,
                kind=item["kind"],
                capacity_ml=item.get("capacity_ml"),
                reagent=item.get("reagent"),
                label_molar=item.get("label_molar"),
                location=item.get("location"),
                liquid_mass_g=0.0 if item["kind"] == "tube" else None,
            )
        beaker = state.E.get("beaker")
        if beaker is not None:
            # The protocol hands out a sample of known volume; its mass is the agent's estimate.
            beaker.liquid_mass_g = self.sample_ml
        self.refresh(state, frame)
        if tool_pose is not None:
            state.A.tool_pose = list(tool_pose)
        self._readings(state, readings)
        return state

    def refresh(self, state: LabState, frame: RGBDFrame) -> list[str]:
        """Re-detect labware in ``frame`` and update poses in place; returns the ids found."""
        catalogue = {k: v for k, v in self.catalogue.items() if k in state.E and k != state.A.holding}
        found = detect(frame.rgb, frame.depth_m, frame.fx, frame.fy, frame.cx, frame.cy, frame.camera_to_base, catalogue)
        for det in found:
            obj = state.E[det.id]
            obj.pose = [*np.round(det.grasp_point, 4).tolist(), 1.0, 0.0, 0.0, 0.0]
            obj.confidence = round(det.confidence, 3)
        state.O.frame_t_lab = frame.t_lab
        return [d.id for d in found]

    @staticmethod
    def _readings(state: LabState, r: SensorReadings) -> None:
        state.O.balance_g = r.balance_g
        state.O.balance_stable = r.balance_stable
        state.O.ph = r.ph
        state.O.ec_us_cm = r.ec_us_cm
        state.t_lab = r.t_lab

    # ------------------------------------------------------------------ U(s_t, a_t, y_{t+1})

    def update(self, state: LabState, act: dict[str, Any], ok: bool, feedback: dict[str, Any], fault: str | None, readings: SensorReadings) -> LabState:
        new = state.copy()
        new.O.last_feedback = {k: v for k, v in feedback.items() if k != "tool_pose"}
        new.O.last_fault = fault
        if "tool_pose" in feedback:
            new.A.tool_pose = list(feedback["tool_pose"])
        if ok:
            self._apply(new, state, act, feedback)
        # Gripper state is reported even after a fault: trust the hardware over the plan.
        new.A.holding = feedback.get("holding", new.A.holding)
        new.A.gripper = feedback.get("gripper", new.A.gripper)
        self._readings(new, readings)
        return new

    def _apply(self, new: LabState, old: LabState, act: dict[str, Any], fb: dict[str, Any]) -> None:
        name, args = act["action"], act.get("args", {})
        if name == "grasp":
            new.E[args["object"]].location = "gripper"
            new.A.interacting_with = args["object"]
        elif name == "place":
            held = old.A.holding
            if held is not None:
                new.E[held].location = self.inventory[held].get("location") if args["location"] == "home" else args["location"]
            new.A.interacting_with = None
        elif name == "dispense":
            tube = new.E[old.A.holding]
            tube.liquid_mass_g = (tube.liquid_mass_g or 0.0) + float(args["mass_g"])
        elif name == "pour":
            target = new.E[args["target"]]
            src = new.E[old.A.holding]
            before, after = old.O.balance_g, fb.get("balance_g")
            delivered = float(after - before) if before is not None and after is not None else float(args["mass_g"])
            target.liquid_mass_g = (target.liquid_mass_g or 0.0) + delivered
            # The balance says what arrived; what did not is still in the source (or spilled:
            # the agent cannot tell, so it assumes the source kept it).
            src.liquid_mass_g = max(0.0, (src.liquid_mass_g or 0.0) - max(delivered, 0.0))
            target.stirred_since_addition = False
            new.additions.append({"reagent": src.reagent, "mass_g": round(delivered, 3), "requested_g": float(args["mass_g"]), "t_lab": new.t_lab})
        elif name == "stir":
            new.E[args["target"]].stirred_since_addition = True
        elif name == "measure":
            target = new.E[args["target"]]
            probe = new.E.get("probe")
            target.last_ph = fb.get("ph", target.last_ph)
            target.last_ec_us_cm = fb.get("ec_us_cm", target.last_ec_us_cm)
            if probe is not None:
                probe.clean, probe.last_in = False, args["target"]
            new.readings.append({"target": args["target"], "ph": fb.get("ph"), "ec_us_cm": fb.get("ec_us_cm"), "settled": fb.get("settled"), "t_lab": new.t_lab, "after_additions": len(new.additions)})
        elif name == "rinse":
            probe = new.E.get("probe")
            if probe is not None:
                probe.clean = True
