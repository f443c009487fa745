"""``Lab``: the in-process MuJoCo lab that the agent drives through its LabInterface.

The Lab owns the physics (``MjModel``/``MjData``), the liquids in each vessel (PHREEQC
``Solution`` for the aqueous sample, plain masses for stocks and pourable liquids), the
instruments, the fault injector and the hidden lab profile. The agent gets camera frames, sensor
readings and action results, exactly what a real bench would give; ``truth()`` exists for tests
and benchmarks only and is not part of the agent's protocol.
"""

from __future__ import annotations

import copy
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from sim import scene as sc
from sim.actions import LabActions
from sim.faults import FaultConfig, FaultInjector, FaultKind
from sim.grasp import gripper_datasheet
from sim.balance import Balance
from sim.instruments import Dispenser, WaterQualityMeter
from sim.mixing import MixingParams, MixingState
from sim.motion import ActionError
from sim.physics import BenchPhysics, model_arrays
from sim.profile import LabProfile, ProfileChange, SampleBuffer
from sim.robot import ArmKinematics, tool_rotation
from sim.camera import RGBDFrame, capture, offscreen_renderer
from sim.scenarios import POUR_LIQUIDS, SCENARIOS, Vessel, parse_scenario, sample_for, scene_for


@dataclass(kw_only=True)
class LabCfg:
    """How the lab is built and run.

    Attributes:
        lab_id: Identity of the bench; the hidden profile is a function of it (and its seed).
        profile_seed: Seed of the hidden profile (used only when no stored profile exists).
        profile_dir: Where the profile of ``lab_id`` persists across runs (``None``: in memory).
        scene: What is on the bench (the pH / EC bench by default).
        sample_water_ml: Override the hidden profile's sample volume, mL (``None``: the profile's).
        camera: Render RGB-D frames (off: capture_rgbd raises).
        control_dt_s: Period at which instruments and controllers update, s.
        stock_ml: Stock in each station's bottle at reset, mL.
        faults: Fault probabilities and forced triggers (default: none).
        pour_liquid: Liquid in the source beaker of the ``pour`` scenario.
        pour_source_g: How much of it, g.
        stock_ml_by_reagent: Stock at reset of the named reagents' bottles, mL (the rest get
            ``stock_ml``).
        sheet_notes: What a person wrote on the inventory sheet about an object, by its id
            (merged into its entry: ``{"probe": {"clean": False}}``); see ``sim.variants``.
        empty_beakers: Beakers of the bench that start empty in every scenario (spare
            glassware beside the sample; ``sim.variants.with_spares``).
        spare_bottles: Full spare bottles on the shelf, reagent -> mL, one of each: the
            ``swap_bottle`` action puts one on its station (``sim.bench_services``).
        tare_at_reset: Tare the balance with the starting load on it (off: it reads the gross
            load, as a balance nobody zeroed does).
        stock_strength: Reagent -> factor on its bottle's true concentration (a bottle made up
            at another strength than its label says).
        viscosity_factor: Factor on the viscosity of the pour scenario's liquid (a liquid more
            viscous than its label).
        off_mark: Beaker -> (x, y) it stands at instead of its place in the scenario, m (the
            sheet still gives its mark).
    """

    lab_id: str = "lab-1"
    profile_seed: int = 0
    profile_dir: str | Path | None = None
    scene: sc.SceneCfg = field(default_factory=sc.SceneCfg)
    sample_water_ml: float | None = None
    camera: bool = True
    control_dt_s: float = 0.02
    stock_ml: float = 500.0
    faults: FaultConfig | None = None
    pour_liquid: str = "water"
    pour_source_g: float = 120.0
    stock_ml_by_reagent: dict[str, float] = field(default_factory=dict)
    sheet_notes: dict[str, dict[str, Any]] = field(default_factory=dict)
    empty_beakers: tuple[str, ...] = ()
    spare_bottles: dict[str, float] = field(default_factory=dict)
    tare_at_reset: bool = True
    stock_strength: dict[str, float] = field(default_factory=dict)
    viscosity_factor: float = 1.0
    off_mark: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class SensorReadings:
    balance_g: float | None
    balance_stable: bool
    ph: float | None
    ec_us_cm: float | None
    t_lab: float


#: Instrument samples the lab keeps between two ``sensor_log`` calls (an hour at 10 Hz).
SENSOR_LOG_MAX = 36_000


@dataclass
class ActionResult:
    ok: bool
    fault: str | None
    message: str
    feedback: dict[str, Any]
    lab_time_s: float


class Lab(BenchPhysics):
    """A simulated bench. Satisfies ``agents.lab_interface.LabInterface`` structurally.

    What its actions act on (model, data, stepping, instruments, liquids) is ``BenchPhysics``.

    Args:
        cfg: How the lab is built.
        seed: Seed of the first trial (noise, faults); ``reset`` may give another.
        scenario: Scenario of the first trial.
    """

    def __init__(self, cfg: LabCfg | None = None, *, seed: int = 0, scenario: str = "ph"):
        self.cfg = cfg or LabCfg()
        if self.cfg.profile_dir is not None:
            self.profile = LabProfile.load_or_create(self.cfg.profile_dir, self.cfg.lab_id, self.cfg.profile_seed)
        else:
            self.profile = LabProfile.generate(self.cfg.lab_id, self.cfg.profile_seed)
        # Compiled models by scene key, with their writable arrays as compiled (``model_arrays``).
        self._models: dict[str, tuple[mujoco.MjModel, sc.SceneCfg, mujoco.MjSpec, dict[str, np.ndarray]]] = {}
        self._scene_key: str | None = None
        self._renderer: mujoco.Renderer | None = None
        self.kin = ArmKinematics(self.cfg.scene.arm)
        self.actions = LabActions(self)
        self.reset(seed, scenario)

    # ------------------------------------------------------------------ set-up

    def _load_scene(self, scenario: str) -> None:
        key = "pour" if scenario == "pour" else "bench"
        if key == self._scene_key:
            return
        if key not in self._models:
            scene = scene_for(self.cfg.scene, scenario)
            if self.cfg.off_mark:
                scene = replace(scene, beakers=[replace(v, pos=self.cfg.off_mark.get(v.name, v.pos)) for v in scene.beakers])
            model, spec = sc.compile_scene(scene)
            self._models[key] = (model, scene, spec, model_arrays(model))
        model, scene, self._spec, compiled = self._models[key]
        self.bind(model, scene, self.cfg.control_dt_s, compiled)
        self._scene_key = key
        self.close()

    def reset(self, seed: int | None = None, scenario: str = "ph", liquid: str | None = None) -> None:
        """Put the bench back in its starting state for ``scenario``.

        Scenarios: ``ph`` and ``phec`` (the sample beaker on the balance, reagent stations),
        ``pour`` (an empty 100 mL beaker on the balance and a 250 mL ``source_beaker`` of
        ``liquid``, or ``LabCfg.pour_liquid`` when None; a person's ``"pour:olive_oil"`` names
        it in the scenario).
        """
        if seed is not None:
            self.seed = int(seed)
        elif not hasattr(self, "seed"):
            self.seed = 0
        name, liquid = parse_scenario(scenario, liquid or self.cfg.pour_liquid)
        self._load_scene(name)
        self.rng = np.random.default_rng(self.seed)
        self.scenario = name
        self.pour_liquid = liquid if name == "pour" else None
        self.faults = FaultInjector(self.cfg.faults, self.seed)
        self.fault_log: list[dict[str, Any]] = []
        self.reset_data()
        self.t_lab = 0.0
        self.holding: str | None = None
        self.spilled_g = 0.0  # liquid that missed its target or fell with a dropped vessel
        self.pan_spill_g = 0.0  # the part of it lying on the balance pan
        self.balance = Balance(self.rng, self.profile.balance_spec())
        self.meter = WaterQualityMeter(self.rng, slope_fraction=self.profile.ph_slope_fraction, offset_ph=self.profile.ph_offset)
        if self.faults.check(FaultKind.METER_DRIFT, "trial start"):
            self.meter.drift_ph_per_h = self.faults.config.meter_drift_ph_per_h
            self.fault_log.append({"kind": FaultKind.METER_DRIFT.value, "t_lab": 0.0})
        self.stirring = False
        self.stir_target = None
        self.stream_impact_g = 0.0
        self._last_read: SensorReadings | None = None
        self.last_measure = None
        self.stock_left_ml = {st.reagent: self.cfg.stock_ml_by_reagent.get(st.reagent, self.cfg.stock_ml) for st in self.scene.stations}
        self.spares_left = dict(self.cfg.spare_bottles)
        self.full_bottle_ml = self.cfg.stock_ml
        self.flow_overrides = self._flow_overrides(liquid if name == "pour" else None)
        self.dispensers = {
            st.reagent: Dispenser(st.reagent, self.profile.true_molar(st.reagent) * self.cfg.stock_strength.get(st.reagent, 1.0), self.rng, bias=self.profile.dispenser_bias)
            for st in self.scene.stations
            if st.reagent != "water"
        }
        self.vessels: dict[str, Vessel] = {}
        for v in self.scene.beakers:
            vessel = Vessel(cfg=v, mixing=self._mixing())
            if name == "pour":
                if v.name != "beaker":
                    vessel.bulk_liquid, vessel.bulk_g = liquid, self.cfg.pour_source_g
                else:
                    vessel.bulk_liquid = liquid
            elif v.name not in self.cfg.empty_beakers:
                vessel.solution = self._sample().make_solution()
            self.vessels[v.name] = vessel
        for st in self.scene.stations:
            molar = self.dispensers[st.reagent].molar if st.reagent in self.dispensers else None
            self.vessels[st.tube] = Vessel(cfg=next(t for t in self.scene.tubes or [] if t.name == st.tube), stock_reagent=st.reagent, stock_molar=molar)
        self.sync_masses()
        self.start_pose(self.scene.arm.home_q)
        self.keep_awake_on_pan()
        self.hold_arm()
        # Let everything come to rest on the table and the balance settle before t = 0.
        self.advance(1.5, physics=True)
        self.balance.settle(self.load_on_pan_g())
        self.advance(1.0, physics=True)
        self.t_lab = 0.0
        if self.cfg.tare_at_reset:
            self.balance.tare()
        # What the displays show at their own rate, from t = 0 (sensor_log hands it out).
        self.sensor_samples: deque[SensorReadings] = deque(maxlen=SENSOR_LOG_MAX)
        self._next_sample_t = self.balance.spec.display_interval_s

    def _flow_overrides(self, liquid: str | None) -> dict[str, Any]:
        """This trial's flow of a liquid that differs from the profile's (``viscosity_factor``)."""
        if liquid is None or self.cfg.viscosity_factor == 1.0:
            return {}
        flow = self.profile.liquids[liquid]
        return {liquid: replace(flow, viscosity_mpa_s=round(flow.viscosity_mpa_s * self.cfg.viscosity_factor, 4))}

    def _sample(self) -> SampleBuffer:
        """The sample handed out this trial (the profile's, with ``sample_water_ml`` if set)."""
        sample = sample_for(self.scenario, self.profile.sample)
        if self.cfg.sample_water_ml is not None:
            sample = replace(sample, water_ml=self.cfg.sample_water_ml)
        return sample

    def _mixing(self) -> MixingState:
        return MixingState(MixingParams(stirred_tau_s=self.profile.mixing_stirred_tau_s, unstirred_tau_s=self.profile.mixing_unstirred_tau_s))

    @property
    def profile_id(self) -> str:
        """Names the hidden profile in force (lab, seed, drift so far) without revealing it."""
        return f"{self.profile.lab_id}:{self.profile.seed}:t{self.profile.trial}"

    def start_trial(self, n: int) -> list[ProfileChange]:
        """Advance the hidden profile to trial ``n`` (drift events: a new bottle every N trials).

        Call before ``reset`` of trial ``n``; the new bottles take effect at that reset. With a
        ``profile_dir`` the advanced profile is saved, so the next run continues from it.
        Returns what changed (for the simulator's own log; the agent never sees it).
        """
        changes = self.profile.on_trial(n)
        if self.cfg.profile_dir is not None:
            self.profile.save(self.cfg.profile_dir)
        return changes

    # ------------------------------------------------------------------ LabInterface

    def clock(self) -> float:
        """Lab time since the last reset, s."""
        return self.t_lab

    def scene_objects(self) -> list[str]:
        return [item["id"] for item in self.inventory()]

    def inventory(self) -> list[dict[str, Any]]:
        """The inventory sheet: what a technician wrote down (labels, capacities), not truth."""
        items: list[dict[str, Any]] = []
        for v in self.scene.beakers:
            loc = "balance" if v.pos == self.scene.balance_pos else "bench"
            # ``mass_g``: the empty glass's tare, as written on the sheet (what it holds is not).
            item = {"id": v.name, "kind": "beaker", "capacity_ml": v.capacity_ml, "radius_m": v.radius_m, "height_m": v.height_m, "mass_g": v.glass_mass_g, "location": loc}
            if self.scenario == "pour" and v.name != "beaker":
                item["liquid"] = self.pour_liquid
            elif self.scenario == "pour" or v.name in self.cfg.empty_beakers:
                item["contents"] = "empty"
            else:
                # The protocol's note on the beaker: a sample of this nominal volume.
                item["contents"], item["sample_ml"] = "sample", round(self._sample().water_ml, 1)
            items.append(item)
        for st in self.scene.stations:
            items.append({"id": st.name, "kind": "station", "reagent": st.reagent, "label_molar": st.label_molar, "stock_ml": self.stock_left_ml[st.reagent], "tube": st.tube})
        for st in self.scene.stations:
            if st.reagent in self.cfg.spare_bottles:
                items.append({"id": st.name.replace("station_", "spare_", 1), "kind": "spare_bottle", "reagent": st.reagent, "label_molar": st.label_molar,
                              "stock_ml": self.spares_left.get(st.reagent, 0.0), "station": st.name, "location": "shelf"})
        for v in self.scene.tubes or []:
            items.append({"id": v.name, "kind": "tube", "capacity_ml": v.capacity_ml, "radius_m": v.radius_m, "height_m": v.height_m, "mass_g": v.glass_mass_g, "reagent": self.vessels[v.name].stock_reagent, "location": "rack"})
        for t in self.scene.tools:
            items.append({"id": t.name, "kind": t.name, "location": "holder", "height_m": t.height_m, "radius_m": t.radius_m, "mass_g": t.mass_g})
        items.append({"id": "rinse_cup", "kind": "rinse_cup"})
        for item in items:
            item.update(self.cfg.sheet_notes.get(item["id"], {}))
        return items

    def robot_limits(self) -> dict[str, Any]:
        """What the arm's datasheet and the bench's instruments promise.

        ``reach_min``/``reach_max``: an outer box around the bench's work area (every labware
        item lies inside it); not every point of it is reachable. ``reach_envelope`` is the
        tighter rule for a tool-down tcp at ``p``: the wrist centre ``p + (0, 0, wrist_offset_m)``
        lies within ``r_max`` of the shoulder and ``p`` at least ``r_min_horizontal`` from the
        base's vertical axis (true for >99 % of such points); ``Lab.reachable(p)`` is exact.
        """
        return {
            "reach_min": [-0.46, -0.16, 0.0],
            "reach_max": [0.46, 0.34, 0.42],
            "reach_envelope": {"shoulder": self.kin.base.round(4).tolist(), "wrist_offset_m": 0.21, "r_max": 0.72, "r_min_horizontal": 0.30},
            "balance_capacity_g": self.balance.spec.capacity_g,
            # Where labware may be put down and what stands on the bench (the gate's place and
            # grasp rules; an installation drawing of a real bench gives the same).
            "graspable": self.scene.graspables(),
            "surfaces": self._surfaces(),
            "fixtures": self._fixtures(),
            "probe_min_immersion_m": 0.012,
            "max_tilt_rad": 2.0,
            "joint_speed_rad_s": [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
            "gripper": gripper_datasheet(),
        }

    def _surfaces(self) -> list[dict[str, Any]]:
        """Level surfaces labware stands on: the bench top (z = 0) and the balance pan."""
        bx, by = self.scene.balance_pos
        return [
            {"name": "balance", "z_m": sc.BALANCE_TOP_Z, "centre": [bx, by], "radius_m": sc.PAN_RADIUS_M},
            {"name": "bench", "z_m": 0.0, "x": [-0.65, 0.65], "y": [-0.35, 0.69]},
        ]

    def _fixtures(self) -> list[dict[str, Any]]:
        """Fixed furniture on the bench top (x/y extents, m): the balance housing, the tube rack."""
        bx, by = self.scene.balance_pos
        out: list[dict[str, Any]] = [{"name": "balance", "x": [bx - 0.08, bx + 0.08], "y": [by - 0.13, by + 0.09]}]
        tubes = self.scene.tubes or []
        if tubes:
            xs, y = [t.pos[0] for t in tubes], tubes[0].pos[1]
            out.append({"name": "tube_rack", "x": [min(xs) - 0.03, max(xs) + 0.03], "y": [y - 0.02, y + 0.02]})
        return out

    def reachable(self, point: list[float] | np.ndarray, tilt: float = 0.0) -> bool:
        """Whether the arm can put its tcp at ``point`` (m, world frame) pointing down."""
        return self.kin.reachable(np.asarray(point, dtype=float), tilt)

    def _instrument_tick(self, dt: float, *, stepped: bool = True) -> None:
        super()._instrument_tick(dt, stepped=stepped)
        # The displays update every display_interval_s (the balance's 0.1 s): keep what they
        # showed at that rate. Reading a display draws no random numbers, so a trial with
        # the log runs exactly as one without.
        samples = getattr(self, "sensor_samples", None)
        if samples is not None and self.t_lab + 1e-9 >= self._next_sample_t:
            self._next_sample_t += self.balance.spec.display_interval_s
            b, m = self.balance.reading, self.meter.reading
            samples.append(SensorReadings(b.value_g, b.stable, m.ph, m.ec_us_cm if m.ph is not None else None, round(self.t_lab, 4)))

    def sensor_log(self) -> list[SensorReadings]:
        """The instruments' readings at their own rate (every 0.1 s of lab time, the balance
        display's interval) since the last call, oldest first; the log is emptied."""
        samples = getattr(self, "sensor_samples", None)
        if not samples:
            return []
        out = list(samples)
        samples.clear()
        return out

    def read_sensors(self) -> SensorReadings:
        b = self.balance.reading
        m = self.meter.reading
        r = SensorReadings(balance_g=b.value_g, balance_stable=b.stable, ph=m.ph, ec_us_cm=m.ec_us_cm if m.ph is not None else None, t_lab=self.t_lab)
        if self.faults.check(FaultKind.MISSING_READING, "read_sensors"):
            r = SensorReadings(balance_g=None, balance_stable=False, ph=None, ec_us_cm=None, t_lab=self.t_lab)
        elif self._last_read is not None and self.faults.check(FaultKind.STUCK_READING, "read_sensors"):
            r = replace(self._last_read, t_lab=self.t_lab)
        self._last_read = r
        return r

    def capture_rgbd(self) -> RGBDFrame:
        """One 640x480 RGB frame and its depth (m along the optical axis), D435-like intrinsics."""
        if not self.cfg.camera:
            raise RuntimeError("this lab was built with camera=False; build it with LabCfg(camera=True)")
        if self._renderer is None:
            self._renderer = offscreen_renderer(self.model, sc.CAMERA_HEIGHT, sc.CAMERA_WIDTH)
        return capture(self._renderer, self.model, self.data, self.t_lab)

    def execute(self, action: dict[str, Any]) -> ActionResult:
        """Run one atomic action. Never raises for a bad action: it returns a fault."""
        t0 = self.t_lab
        warnings0 = self.warnings()
        try:
            feedback = self.actions.run(action)
            result = ActionResult(True, None, "ok", self._feedback(feedback), self.t_lab - t0)
        except ActionError as exc:
            result = ActionResult(False, exc.code, str(exc), self._feedback(exc.feedback), self.t_lab - t0)
        if self.warnings() != warnings0:
            # A physics blow-up is a simulator bug, not lab behaviour: say so instead of hiding it.
            names = [mujoco.mjtWarning(i).name for i, w in enumerate(self.data.warning) if w.number]
            return ActionResult(False, "sim.unstable", f"MuJoCo reported {', '.join(names)} during {action.get('action')!r}; this is a simulator fault, please report it", result.feedback, result.lab_time_s)
        return result

    def _feedback(self, extra: dict[str, Any]) -> dict[str, Any]:
        b = self.balance.reading
        fb = {
            "gripper": "closed" if self.holding else "open",
            "holding": self.holding,
            "tool_pose": self.tool_pose(),
            "joint_pos": [round(float(q), 4) for q in self.arm_q()],
            "balance_g": b.value_g,
            "balance_stable": b.stable,
            # The fingers' encoders: how a bench tells a dropped object (they close on air).
            "gripper_opening_m": round(self.hand.opening_m(), 4),
        }
        fb.update(extra)
        return fb

    def scene_mjcf(self) -> str:
        """The MJCF XML of the bench in use (meshes referenced by file), for recordings."""
        return self._spec.to_xml()

    def close(self) -> None:
        """Free the renderer (the Lab stays usable; the next frame makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = None

    # ------------------------------------------------------------------ ground truth (tests only)

    def truth(self) -> dict[str, Any]:
        """Simulator ground truth. For tests and benchmarks: the agent never sees this."""
        out: dict[str, Any] = {"t_lab": self.t_lab, "holding": self.holding, "vessels": {}, "spilled_g": self.spilled_g, "pan_spill_g": self.pan_spill_g}
        for name, v in self.vessels.items():
            entry: dict[str, Any] = {"liquid_g": v.liquid_g, "pos": self.body_pos(name).tolist()}
            if v.solution is not None:
                entry.update(ph=v.solution.ph, ec_us_cm=v.solution.ec_us_cm, homogeneity=v.mixing.homogeneity)
            if v.bulk_liquid is not None:
                entry["liquid"] = v.bulk_liquid
            out["vessels"][name] = entry
        for t in self.scene.tools:
            out.setdefault("tools", {})[t.name] = self.body_pos(t.name).tolist()
        out["profile_id"] = self.profile_id
        out["faults"] = [f.to_dict() for f in self.faults.history]
        out["meter_drift_ph_per_h"] = self.meter.drift_ph_per_h
        return out

    def clone(self) -> "Lab":
        """An independent copy of this lab in its present state (the console's preview)."""
        other = copy.copy(self)
        other.model = copy.deepcopy(self.model)
        other.data = copy.deepcopy(self.data)
        other._models = {self._scene_key: (other.model, self.scene, self._spec, self._compiled)}
        other._renderer = None
        for attr in ("rng", "balance", "meter", "vessels", "dispensers", "stock_left_ml", "spares_left", "faults", "fault_log", "profile"):
            setattr(other, attr, copy.deepcopy(getattr(self, attr)))
        # The instruments must draw from the clone's generator, not the original's.
        other.balance._rng = other.meter._rng = other.rng
        for d in other.dispensers.values():
            d._rng = other.rng
        other.sensor_samples = deque(maxlen=SENSOR_LOG_MAX)  # the copy's readings are its own
        other.kin = ArmKinematics(self.cfg.scene.arm)
        other.hand = self.hand.copy_for(other)
        other.actions = LabActions(other)
        # The bench's own scratch and memo state (its mutable parts are per lab).
        other._synced = dict(self._synced)
        other._quat = np.zeros(4)
        return other


__all__ = ["Lab", "LabCfg", "RGBDFrame", "SensorReadings", "ActionResult", "Vessel", "SCENARIOS", "POUR_LIQUIDS", "tool_rotation"]
