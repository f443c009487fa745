"""Observer: builds s_0 from the RGB-D camera and updates s_t from action feedback.

``s_{t+1} = U(s_t, a_t, y_{t+1})`` is transactional: the update works on a copy and either
returns a complete new state or, when the action faulted (or the feedback cannot be applied),
the old state with nothing changed but what the hardware itself reports (the gripper, the tool
pose, the instrument readings, and what the balance measured arriving from a pour stopped
half-way) and the record of the fault. A half-applied state would have the agent believe a pour
happened that did not.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from agents.perception.catalogue import BALANCE_TOP_M, catalogue_for
from agents.lab_interface import RGBDFrame, SensorReadings
from agents.perception.detect import Appearance, clusters, detections, estimate_illuminant
from agents.state import Addition, LabObject, LabState, Reading

# Below this a pour "delivered nothing": the balance's noise and readability, g.
ARRIVAL_THRESHOLD_G = 0.02
# An object the camera did not see again keeps its last pose at a lower confidence.
STALE_FACTOR = 0.7
# Labware is gripped (and its pose reported) this far below its top, m.
GRASP_BELOW_TOP_M = 0.010
# A balance reading within this of zero at the start: it was tared with what stands on it, g.
ZEROED_G = 0.5


class Observer:
    """Keeps the agent's lab state from what its camera, gripper and instruments report.

    Args:
        inventory: The lab's inventory sheet (ids, kinds, capacities, labels; no poses).
        catalogue: What each object looks like (default: the bench's colour-coded labware,
            sized from the inventory sheet: ``agents.perception.catalogue.catalogue_for``).
        sample_ml: The sample the protocol hands out in the beaker, mL (its mass, ~1 g/mL).
        fiducials: Also decode ArUco tags on labware (``agents.perception.fiducials``).
    """

    def __init__(self, inventory: list[dict[str, Any]], catalogue: dict[str, Appearance] | None = None, sample_ml: float = 50.0, fiducials: bool = False):
        self.inventory = {item["id"]: item for item in inventory}
        self.catalogue = catalogue or catalogue_for(inventory)
        self.sample_ml = sample_ml
        self.fiducials = fiducials
        # Where each object stood when first seen: its rack slot or holder ("home").
        self.home_pose: dict[str, list[float]] = {}
        self._gain: np.ndarray | None = None  # the room light's colour gain, once estimated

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
                contents=item.get("contents") if item["kind"] == "beaker" else None,
            )
            if "clean" in item:  # the sheet says the probe was left in another solution
                state.E[obj_id].clean = bool(item["clean"])
        for obj_id, obj in state.E.items():
            if obj.kind != "beaker":
                continue
            obj.liquid_mass_g = self._contents_g(self.inventory[obj_id])
        self.refresh(state, frame)
        self.home_pose = {k: list(o.pose) for k, o in state.E.items() if o.pose is not None}
        if tool_pose is not None:
            state.A.tool_pose = list(tool_pose)
        self._readings(state, readings)
        if readings.balance_g is not None:
            state.O.balance_zeroed = abs(float(readings.balance_g)) <= ZEROED_G
        return state

    def _contents_g(self, item: dict[str, Any]) -> float | None:
        """What a beaker holds at the start, g, from the sheet's note on it (``None``: unknown).

        A source vessel of a liquid may say how much it holds; a beaker noted as holding the
        sample holds the sample's volume (~1 g/mL; the sheet's volume, else the protocol's);
        one noted empty holds nothing. Where the sheet says nothing the agent does not know:
        standing on the balance does not make a beaker the sample beaker. From then on the
        balance says what arrives (``_apply_pour``).
        """
        if "liquid" in item:
            return item.get("liquid_g")
        contents = item.get("contents")
        if contents == "empty":
            return 0.0
        if contents == "sample":
            return float(item.get("sample_ml") or self.sample_ml)
        if contents is None and item.get("location") != "balance":
            return 0.0
        return None

    def refresh(self, state: LabState, frame: RGBDFrame) -> list[str]:
        """Re-detect labware in ``frame`` and update poses in place; returns the ids found.

        What the camera did not find this time keeps its last pose at a lower confidence
        (``STALE_FACTOR``): the arm may hide it for a frame, but a belief not confirmed
        should not stay certain. The held object is not looked for: it moves with the hand.
        """
        wanted = {k: v for k, v in self.catalogue.items() if k in state.E and k != state.A.holding}
        segments = clusters(frame.rgb, frame.depth_m, frame.fx, frame.fy, frame.cx, frame.cy, frame.camera_to_base)
        if self._gain is None:
            # The room's light is estimated once per trial, from the first frame that shows
            # enough labware (a grid search over colour gains: the costliest part of a
            # refresh); it does not change within a trial.
            self._gain = estimate_illuminant(segments, wanted)
        gain = self._gain if self._gain is not None else np.ones(3)
        found = detections(frame.rgb, segments, wanted, gain, fiducials=self.fiducials)
        found += self._off_their_surface(state, frame, segments, wanted, found, gain)
        seen = set()
        for det in found:
            obj = state.E[det.id]
            obj.pose = [*np.round(det.grasp_point, 4).tolist(), 1.0, 0.0, 0.0, 0.0]
            obj.confidence = round(det.confidence, 3)
            seen.add(det.id)
        for obj_id in wanted:
            obj = state.E[obj_id]
            if obj_id not in seen and obj.pose is not None:
                obj.confidence = round(obj.confidence * STALE_FACTOR, 3)
        state.O.frame_t_lab = frame.t_lab
        return [d.id for d in found]

    def _off_their_surface(self, state: LabState, frame: RGBDFrame, segments: list[Any], wanted: dict[str, Appearance], found: list[Any],
                           gain: np.ndarray | None) -> list[Any]:
        """Beakers not seen where the agent believes they stand, looked for on the other surface.

        A beaker's expected height depends on whether it stands on the balance pan or on the
        bench; one that someone put beside the balance (or on it) is only found at the other
        height. Looked for among the clusters no other object took; when found, the belief of
        where it stands follows the camera (and so does its expected height from then on).
        """
        missing = [k for k in wanted if k not in {d.id for d in found} and state.E[k].kind == "beaker"]
        if not missing:
            return []
        taken = [d.top_centre[:2] for d in found]
        free = [c for c in segments if all(np.linalg.norm(np.asarray(c.points)[:, :2].mean(axis=0) - t) > 0.03 for t in taken)]
        alt = {k: replace(wanted[k], height_m=round(wanted[k].height_m + (-BALANCE_TOP_M if state.E[k].location == "balance" else BALANCE_TOP_M), 4))
               for k in missing}
        again = detections(frame.rgb, free, alt, gain if gain is not None else np.ones(3), fiducials=self.fiducials)
        for det in again:
            obj = state.E[det.id]
            obj.location = "bench" if obj.location == "balance" else "balance"
            self.catalogue[det.id] = alt[det.id]
        return again

    def _stands_on(self, obj_id: str, location: str | None) -> None:
        """The expected height of ``obj_id`` once it stands on ``location`` (its catalogue entry)."""
        item, app = self.inventory.get(obj_id, {}), self.catalogue.get(obj_id)
        if app is None or not item.get("height_m"):
            return
        self.catalogue[obj_id] = replace(app, height_m=round(float(item["height_m"]) + (BALANCE_TOP_M if location == "balance" else 0.0), 4))

    @staticmethod
    def _readings(state: LabState, r: SensorReadings) -> None:
        state.O.balance_g = r.balance_g
        state.O.balance_stable = r.balance_stable
        state.O.ph = r.ph
        state.O.ec_us_cm = r.ec_us_cm
        state.t_lab = r.t_lab

    # ------------------------------------------------------------------ U(s_t, a_t, y_{t+1})

    def update(self, state: LabState, act: dict[str, Any], ok: bool, feedback: dict[str, Any], fault: str | None, readings: SensorReadings) -> LabState:
        """The state after ``act`` with result ``ok``/``fault`` and ``feedback``; ``state`` is
        never modified. On a fault only hardware-reported facts change (see module doc)."""
        new = state.copy()
        new.O.last_feedback = {k: v for k, v in feedback.items() if k not in ("tool_pose", "joint_pos")}
        new.O.last_fault = fault
        try:
            if ok:
                self._apply(new, state, act, feedback)
            elif isinstance(act, dict) and act.get("action") == "pour":
                # A pour stopped half-way may still have delivered: the balance measured it.
                self._apply_pour(new, state, act.get("args", {}), feedback, measured_only=True)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            # Feedback the agent cannot make sense of: keep the old belief, say why.
            new = state.copy()
            new.O.last_feedback = {k: v for k, v in feedback.items() if k not in ("tool_pose", "joint_pos")}
            new.O.last_fault = f"observer.unapplied: {type(exc).__name__}: {exc}"
        if not ok and isinstance(act, dict) and act.get("action") == "request_assistance" and str(fault or "").startswith("assist."):
            args = act.get("args") or {}
            new.declined.append(f"{args.get('request')}:{args.get('target')}")
        self._hardware(new, state, feedback)
        self._readings(new, readings)
        return new

    def _hardware(self, new: LabState, old: LabState, fb: dict[str, Any]) -> None:
        """What the arm reports about itself holds whatever happened to the action."""
        if "tool_pose" in fb:
            new.A.tool_pose = list(fb["tool_pose"])
        if "gripper" in fb:
            new.A.gripper = fb["gripper"]
        if "holding" in fb:
            new.A.holding = fb["holding"]
        held_before = old.A.holding
        if held_before is not None and new.A.holding is None and held_before in new.E and new.E[held_before].location == "gripper":
            # It left the hand without a place: dropped. Where it lies only the camera can say.
            obj = new.E[held_before]
            obj.location, obj.confidence = None, 0.0
            if obj.kind in ("tube", "beaker") and obj.liquid_mass_g:
                obj.liquid_mass_g = 0.0  # an open vessel that falls loses what it held
            new.A.interacting_with = None
        if new.A.holding is not None and new.A.holding in new.E:
            held = new.E[new.A.holding]
            held.location = "gripper"
            held.pose = [round(v, 4) for v in new.A.tool_pose[:3]] + [1.0, 0.0, 0.0, 0.0]

    def _apply(self, new: LabState, old: LabState, act: dict[str, Any], fb: dict[str, Any]) -> None:
        name, args = act["action"], act.get("args", {})
        if name == "grasp":
            new.E[args["object"]].location = "gripper"
            new.A.interacting_with = args["object"]
        elif name == "place":
            held = old.A.holding
            if held is not None:
                obj = new.E[held]
                obj.location = self.inventory[held].get("location") if args["location"] == "home" else args["location"]
                # Back home: where it first stood; elsewhere: where it was put ('at', its
                # centre). The next camera frame confirms or corrects it; until then (and in a
                # dry run, which has no camera) the spot is known to be taken.
                if args["location"] == "home" and held in self.home_pose:
                    obj.pose = list(self.home_pose[held])
                elif args["location"] != "home" and args.get("at") is not None:
                    obj.pose = self._placed_pose(args["at"], held)
                if obj.kind == "beaker":
                    self._stands_on(held, obj.location)
                    new.O.balance_zeroed = False if obj.location == "balance" or old.E[held].location == "balance" else new.O.balance_zeroed
            new.A.interacting_with = None
        elif name == "dispense":
            tube = new.E[old.A.holding]
            tube.liquid_mass_g = (tube.liquid_mass_g or 0.0) + float(args["mass_g"])
            new.dispensed_g[args["reagent"]] = round(new.dispensed_g.get(args["reagent"], 0.0) + float(args["mass_g"]), 4)
            if fb.get("overflow"):
                tube.liquid_mass_g = min(tube.liquid_mass_g, tube.capacity_ml or tube.liquid_mass_g)
        elif name == "pour":
            self._apply_pour(new, old, args, fb)
        elif name == "stir":
            new.E[args["target"]].stirred_since_addition = True
        elif name == "measure":
            target = new.E[args["target"]]
            probe = new.E.get("probe")
            target.last_ph = fb.get("ph", target.last_ph)
            target.last_ec_us_cm = fb.get("ec_us_cm", target.last_ec_us_cm)
            if probe is not None:
                probe.clean, probe.last_in = False, args["target"]
            new.readings.append(Reading(target=args["target"], ph=fb.get("ph"), ec_us_cm=fb.get("ec_us_cm"), settled=fb.get("settled"), t_lab=fb.get("t_lab", new.t_lab), after_additions=len(new.additions)))
        elif name == "rinse":
            probe = new.E.get("probe")
            if probe is not None:
                probe.clean = True
        elif name == "tare":
            new.O.balance_zeroed = True
        elif name in ("swap_bottle", "request_assistance") and fb.get("stock_ml") is not None:
            self._new_bottle(new, args["target"], float(fb["stock_ml"]), spare=name == "swap_bottle")

    def _new_bottle(self, new: LabState, station: str, stock_ml: float, spare: bool) -> None:
        """A full bottle on ``station``: the agent's copy of the sheet says so (and the spare is
        off the shelf), and nothing has been drawn from the new bottle yet."""
        item = self.inventory.get(station)
        if item is None:
            return
        item["stock_ml"] = stock_ml
        reagent = item.get("reagent")
        new.dispensed_g.pop(reagent, None)
        if spare:
            for other in self.inventory.values():
                if other.get("kind") == "spare_bottle" and other.get("station") == station:
                    other["stock_ml"] = 0.0

    def _placed_pose(self, at: list[float], obj_id: str) -> list[float]:
        """The pose (its grasp point, as the camera reports it) of an object put down with its
        centre at ``at``."""
        h = float(self.inventory.get(obj_id, {}).get("height_m") or 0.0)
        x, y, z = (float(v) for v in at[:3])
        return [round(x, 4), round(y, 4), round(z + max(h / 2 - GRASP_BELOW_TOP_M, 0.0), 4), 1.0, 0.0, 0.0, 0.0]

    def _apply_pour(self, new: LabState, old: LabState, args: dict[str, Any], fb: dict[str, Any], measured_only: bool = False) -> None:
        """The balance says what arrived; what did not is still in the source.

        A pour into a vessel on the balance is judged by the balance alone (before -> after),
        not by what was asked: a pour that delivered nothing is no addition, and the next plan
        must see the sample unchanged and the tube still full. ``measured_only``: the pour
        faulted, so only a measured arrival counts (never the requested mass).
        """
        if old.A.holding not in new.E or args.get("target") not in new.E:
            return
        target = new.E[args["target"]]
        src = new.E[old.A.holding]
        # Where the agent believes the target stands (the sheet's mark, then the camera and its own moves).
        on_balance = old.E[args["target"]].location == "balance"
        before, after = old.O.balance_g, fb.get("balance_g")
        if fb.get("delivered_g") is not None:
            delivered = float(fb["delivered_g"])
        elif on_balance and before is not None and after is not None:
            delivered = float(after) - float(before)
        elif measured_only:
            return
        else:
            delivered = float(args["mass_g"])  # nothing measures it: the agent's own estimate
        delivered = max(delivered, 0.0)
        new.pours.append({"source": src.id, "target": target.id, "requested_g": float(args["mass_g"]), "delivered_g": round(delivered, 4), "faulted": measured_only, "t_lab": new.t_lab})
        if fb.get("source_empty"):
            # The pour skill tilted to the end and nothing more came: what clings to the glass
            # is a film that will not pour. Counting it as contents would have the next plan
            # pour an empty tube.
            src.liquid_mass_g = 0.0
        if delivered < ARRIVAL_THRESHOLD_G:
            return
        target.liquid_mass_g = (target.liquid_mass_g or 0.0) + delivered
        # What left the source but did not arrive spilled or clings to the glass; the agent
        # cannot tell, so it assumes the source kept it.
        # A source nobody weighed stays unknown (it is not empty for having poured).
        if fb.get("source_empty"):
            src.liquid_mass_g = 0.0
        elif src.liquid_mass_g is not None:
            src.liquid_mass_g = max(0.0, src.liquid_mass_g - delivered)
        if src.contents == "sample" and target.kind == "beaker":
            # The sample itself moved into another beaker (a transfer): no addition to it. What
            # stays in the old one after a pour of all of it is a film, not the sample.
            target.contents, target.stirred_since_addition = "sample", src.stirred_since_addition
            if fb.get("source_empty") or float(args.get("mass_g") or 0.0) >= float(old.E[src.id].liquid_mass_g or 0.0) - 0.5:
                src.contents = "empty"
            return
        if target.kind == "beaker":
            target.stirred_since_addition = False
        reagent = src.reagent if src.kind == "tube" else (self.inventory.get(src.id, {}).get("liquid") or src.id)
        new.additions.append(Addition(reagent=reagent, mass_g=round(delivered, 3), requested_g=float(args["mass_g"]), t_lab=new.t_lab))
