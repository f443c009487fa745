"""A chemistry-only bench: the agent's ``LabInterface`` without robot physics.

For long evolution runs (hundreds of trials) and for tests. It keeps what experience is about
and drops what costs the wall time:

- **kept**: the lab's hidden profile (``sim.profile``: true bottle concentrations, the sample's
  buffer, pH electrode slope/offset, dispenser bias, drift by new bottles), the same PHREEQC
  chemistry (``sim.chemistry.Solution``), dispenser noise (``sim.instruments.Dispenser``),
  reading noise, lab time per action, and camera frames, so the agent's own Observer locates
  the labware from RGB-D exactly as it does on the MuJoCo bench;
- **dropped**: MuJoCo. Grasps succeed where the agent points within 15 mm of the grasp point,
  pours deliver what the tube holds up to the requested mass (minus ``pour_loss_g`` left wetting
  the tube), objects go back exactly where they were, nothing spills.

Frames come from sim's own scene: the default MuJoCo bench (``sim.scene``) rendered at rest by
the bench camera (``sim.benches.scene_frames``), the held object out of view. The agent's
Observer has to find the labware in them exactly as on the MuJoCo bench; nothing of the agent's
own catalogue goes into them, so the perception check is not circular. Labware stands, and
grasp points lie, where that scene puts them. Figures from this bench say "chemistry bench"
wherever they are printed; they are not MuJoCo figures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.benches import scene_frames
from sim.camera import RGBDFrame
from sim.chemistry import Solution
from sim.instruments import Dispenser
# The same reading and result records as the MuJoCo bench: one LabInterface, one shape.
from sim.lab import ActionResult, SensorReadings
from sim.profile import LabProfile, ProfileChange
from sim.scenarios import sample_for

NAME = "chemistry bench (no MuJoCo)"

#: (station, reagent, tube) of the default bench; label concentrations come from the hidden
#: profile's label table.
STATIONS = tuple((st.name, st.reagent, st.tube) for st in scene_frames.scene_cfg().stations)
GRASPABLE = frozenset({*(tube for _, _, tube in STATIONS), "probe", "rod"})
GRASP_TOLERANCE_M = 0.015
#: Lab time each atomic action takes on this bench, s (stir and wait: their duration, plus the
#: stir's 4 s of moving the rod in and out).
LAB_TIME_S = {"move_to": 2.0, "grasp": 3.0, "place": 3.0, "dispense": 4.0, "pour": 10.0, "stir": 30.0,
              "measure": 25.0, "rinse": 8.0, "tare": 2.0, "observe": 0.5, "wait": 5.0, "finish": 0.0}


@dataclass
class _Tube:
    reagent: str
    grams: float = 0.0
    molar: float | None = None


@dataclass
class ChemistryBench:
    """A bench with the hidden profile of ``lab_id`` (seeded by ``profile_seed``)."""

    lab_id: str = "lab-1"
    profile_seed: int = 0
    pour_loss_g: float = 0.005
    profile: LabProfile | None = None
    seed: int = 0
    _t: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        if self.profile is None:
            self.profile = LabProfile.generate(self.lab_id, self.profile_seed, new_bottle_every=0)
        self.reset(self.seed)

    # ------------------------------------------------------------------ the lab's own side

    @property
    def profile_id(self) -> str:
        return f"{self.profile.lab_id}:{self.profile.seed}:t{self.profile.trial}:chem"

    def start_trial(self, n: int) -> list[ProfileChange]:
        """Advance the hidden profile to trial ``n`` (new bottles); as ``sim.Lab.start_trial``."""
        return self.profile.on_trial(n)

    def truth(self) -> dict[str, Any]:
        """For tests and benchmarks only (the agent never sees it)."""
        return {"ph": self.solution.ph, "ec_us_cm": self.solution.ec_us_cm, "profile_id": self.profile_id}

    def scene_mjcf(self) -> str:
        return "<mujoco model='chemistry-bench'/>"

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ LabInterface

    def reset(self, seed: int | None = None, scenario: str = "ph", liquid: str | None = None) -> None:
        if scenario.partition(":")[0] not in ("ph", "phec"):
            raise ValueError(f"the chemistry bench runs the ph and phec scenarios, not {scenario!r}")
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._t = 0.0
        self._sample = sample_for(scenario.partition(":")[0], self.profile.sample)
        self.solution: Solution = self._sample.make_solution()
        self._tare_g = self.solution.mass_g
        self.tubes = {tube: _Tube(reagent) for _, reagent, tube in STATIONS}
        self.dispensers = {r: Dispenser(r, self.profile.true_molar(r), self.rng, bias=self.profile.dispenser_bias) for _, r, _ in STATIONS if r != "water"}
        self.stock_ml = {r: 500.0 for _, r, _ in STATIONS}
        self.holding: str | None = None
        self.probe_clean = True
        self.stirred = True
        self._last_ph: float | None = None
        self._last_ec: float | None = None

    def clock(self) -> float:
        return self._t

    def scene_objects(self) -> list[str]:
        return [i["id"] for i in self.inventory()]

    def inventory(self) -> list[dict[str, Any]]:
        cfg = scene_frames.scene_cfg()
        beaker = next(v for v in cfg.beakers if v.name == "beaker")
        items: list[dict[str, Any]] = [{"id": "beaker", "kind": "beaker", "capacity_ml": beaker.capacity_ml, "radius_m": beaker.radius_m, "height_m": beaker.height_m, "location": "balance",
                                          "contents": "sample", "sample_ml": round(self._sample.water_ml, 1)}]
        for sid, reagent, tube in STATIONS:
            label = self.profile.stocks[reagent].label_molar if reagent in self.profile.stocks else None
            items.append({"id": sid, "kind": "station", "reagent": reagent, "label_molar": label, "stock_ml": self.stock_ml[reagent], "tube": tube})
        for v, (_, reagent, _) in zip(cfg.tubes or [], STATIONS):
            items.append({"id": v.name, "kind": "tube", "capacity_ml": v.capacity_ml, "radius_m": v.radius_m, "height_m": v.height_m, "reagent": reagent, "location": "rack"})
        items += [{"id": t.name, "kind": t.name, "location": "holder", "height_m": t.height_m} for t in cfg.tools]
        items.append({"id": "rinse_cup", "kind": "rinse_cup"})
        return items

    def robot_limits(self) -> dict[str, Any]:
        return {"reach_min": [-0.45, -0.3, 0.0], "reach_max": [0.45, 0.35, 0.45], "balance_capacity_g": 620.0, "probe_min_immersion_m": 0.012, "max_tilt_rad": 2.3}

    def read_sensors(self) -> SensorReadings:
        balance = round(self.solution.mass_g - self._tare_g + float(self.rng.normal(0.0, 0.002)), 3)
        return SensorReadings(balance, True, self._last_ph, self._last_ec, self._t)

    def capture_rgbd(self) -> RGBDFrame:
        """The bench camera's view of the default scene at rest (``sim.benches.scene_frames``)."""
        return scene_frames.frame(self.holding, self.solution.volume_ml, self._t)

    def execute(self, action: dict[str, Any]) -> ActionResult:
        name, args = action.get("action"), dict(action.get("args", {}))
        hint = LAB_TIME_S.get(name, 0.0)
        try:
            fb = getattr(self, f"_do_{name}")(**args)
            dt = float(fb.pop("_dt", hint))
            ok, fault, msg = True, None, ""
        except _Fault as exc:
            fb, dt, ok, fault, msg = {}, hint / 2, False, exc.code, exc.message
        except (AttributeError, TypeError) as exc:
            fb, dt, ok, fault, msg = {}, 0.0, False, "action.unknown", f"{name}: {exc}"
        self._t += dt
        r = self.read_sensors()
        fb = {"gripper": "closed" if self.holding else "open", "holding": self.holding, "balance_g": r.balance_g, "balance_stable": True, **fb}
        return ActionResult(ok, fault, msg, fb, dt)

    # ------------------------------------------------------------------ atomic actions

    def _grasp_point(self, obj: str) -> np.ndarray:
        """Where the scene puts ``obj``'s grasp point, m."""
        return np.array(scene_frames.placements()[obj].grasp)

    def _do_move_to(self, target: str, at: list[float] | None = None) -> dict[str, Any]:
        return {}

    def _do_grasp(self, object: str, at: list[float] | None = None, force_n: float | None = None) -> dict[str, Any]:
        # ``force_n`` is the MuJoCo bench's (friction grasps); here a grasp holds whatever it is.
        if object not in GRASPABLE:
            raise _Fault("grasp.not_graspable", f"{object} cannot be grasped")
        if self.holding is not None:
            raise _Fault("gripper.full", f"already holding {self.holding}")
        if at is None:
            raise _Fault("grasp.no_pose", "grasp needs the observed grasp point 'at' [x, y, z]")
        if float(np.linalg.norm(self._grasp_point(object) - np.asarray(at, float))) > GRASP_TOLERANCE_M:
            raise _Fault("grasp.missed", "closed on air: nothing within 15 mm of the grasp point")
        self.holding = object
        return {"grasped": object}

    def _do_place(self, location: str, at: list[float] | None = None) -> dict[str, Any]:
        held = self._held()
        self.holding = None
        return {"placed": held, "location": location}

    def _do_dispense(self, reagent: str, mass_g: float) -> dict[str, Any]:
        held = self._held("tube")
        tube = self.tubes[held]
        if tube.reagent != reagent:
            raise _Fault("dispense.wrong_tube", f"{held} is the {tube.reagent} tube")
        if reagent == "water":
            tube.grams += mass_g * (1 + float(self.rng.normal(0, 0.01)))
        else:
            d = self.dispensers[reagent]
            out = d.dispense(g=mass_g)
            tube.grams += out.delivered_g
            tube.molar = out.molar
            self.stock_ml[reagent] -= out.delivered_ml
        return {"dispensed_requested_g": mass_g}

    def _do_pour(self, target: str, mass_g: float, kp: float = 2.0, kd: float = 0.2, pre_stop_g: float = 0.0) -> dict[str, Any]:
        held = self._held("tube")
        if target != "beaker":
            raise _Fault("pour.bad_target", f"{target} cannot receive liquid")
        tube = self.tubes[held]
        grams = max(0.0, min(tube.grams, mass_g) - self.pour_loss_g)
        if grams > 0:
            if tube.reagent == "water":
                self.solution.add("water", g=grams)
            else:
                self.solution.add(tube.reagent, molar=tube.molar, g=grams)
            tube.grams -= grams
            self.stirred = False
        return {"poured_target_g": mass_g}

    def _do_stir(self, target: str, duration_s: float) -> dict[str, Any]:
        self._held("rod")
        self.stirred = True
        return {"stirred_s": duration_s, "_dt": duration_s + 4.0}

    def _do_measure(self, target: str, quantities: list[str]) -> dict[str, Any]:
        self._held("probe")
        p = self.profile
        ph = 7.0 + p.ph_slope_fraction * (self.solution.ph - 7.0) + p.ph_offset + float(self.rng.normal(0.0, 0.01))
        ec = self.solution.ec_us_cm * (1.0 + float(self.rng.normal(0.0, 0.005)))
        self._last_ph, self._last_ec = round(ph, 2), round(ec, 0)
        self.probe_clean = False
        out: dict[str, Any] = {"settled": True, "waited_s": 20.0}
        if "ph" in quantities:
            out["ph"] = self._last_ph
        if "ec" in quantities:
            out["ec_us_cm"] = self._last_ec
        return out

    def _do_rinse(self) -> dict[str, Any]:
        self._held("probe")
        self.probe_clean = True
        return {"rinsed": True}

    def _do_tare(self) -> dict[str, Any]:
        self._tare_g = self.solution.mass_g
        return {"tared": True}

    def _do_observe(self) -> dict[str, Any]:
        return {}

    def _do_wait(self, duration_s: float) -> dict[str, Any]:
        return {"_dt": duration_s}

    def _do_finish(self, report: str = "") -> dict[str, Any]:
        return {"finished": True}

    def _held(self, *kinds: str) -> str:
        if self.holding is None:
            raise _Fault("gripper.empty", "nothing in the gripper")
        if kinds and not any(self.holding.startswith(k) for k in kinds):
            raise _Fault("gripper.wrong_object", f"holding {self.holding}, need a {' or '.join(kinds)}")
        return self.holding


class _Fault(Exception):
    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code, self.message = code, message
