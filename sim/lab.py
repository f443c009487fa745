"""``Lab``: the in-process MuJoCo lab that the agent drives through its LabInterface.

The Lab owns the physics (``MjModel``/``MjData``), the liquids in each vessel (PHREEQC
``Solution``), the instruments and the hidden lab profile. The agent gets camera frames, sensor
readings and action results, exactly what a real bench would give; ``truth()`` exists for tests
and benchmarks only and is not part of the agent's protocol.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from sim import scene as sc
from sim.actions import ActionError, LabActions
from sim.chemistry import Solution
from sim.instruments import Balance, BalanceSpec, Dispenser, WaterQualityMeter
from sim.mixing import MixingParams, MixingState
from sim.profile import LabProfile


@dataclass(kw_only=True)
class LabCfg:
    """How the lab is built and run.

    Attributes:
        lab_id: Identity of the bench; the hidden profile is a function of it (and its seed).
        profile_seed: Seed of the hidden profile (persistent across trials of this lab id).
        scene: What is on the bench.
        sample_water_ml: Water in the sample beaker at reset, mL.
        camera: Render RGB-D frames (off: capture_rgbd raises).
        control_dt_s: Period at which instruments and controllers update, s.
        tube_stock_ml: Reagent left in each station bottle at reset, mL.
    """

    lab_id: str = "lab-1"
    profile_seed: int = 0
    scene: sc.SceneCfg = field(default_factory=sc.SceneCfg)
    sample_water_ml: float = 50.0
    camera: bool = True
    control_dt_s: float = 0.02
    stock_ml: float = 500.0


@dataclass
class RGBDFrame:
    rgb: np.ndarray
    depth_m: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    camera_to_base: np.ndarray
    t_lab: float


@dataclass
class SensorReadings:
    balance_g: float | None
    balance_stable: bool
    ph: float | None
    ec_us_cm: float | None
    t_lab: float


@dataclass
class ActionResult:
    ok: bool
    fault: str | None
    message: str
    feedback: dict[str, Any]
    lab_time_s: float


@dataclass
class Vessel:
    """A container and what is in it. Tubes hold one stock; beakers hold a Solution."""

    cfg: sc.VesselCfg
    solution: Solution | None = None  # beakers
    stock_reagent: str | None = None  # tubes
    stock_molar: float | None = None
    stock_g: float = 0.0
    mixing: MixingState = field(default_factory=MixingState)

    @property
    def liquid_g(self) -> float:
        if self.solution is not None:
            return self.solution.mass_g
        return self.stock_g


class Lab:
    """A simulated bench. Satisfies ``agents.lab_interface.LabInterface`` structurally."""

    def __init__(self, cfg: LabCfg | None = None, *, seed: int = 0):
        self.cfg = cfg or LabCfg()
        self.model, self._spec = sc.compile_scene(self.cfg.scene)
        self.data = mujoco.MjData(self.model)
        self.profile = LabProfile.generate(self.cfg.lab_id, self.cfg.profile_seed)
        self._renderer: mujoco.Renderer | None = None
        self._depth_renderer: mujoco.Renderer | None = None
        self._substeps = max(1, round(self.cfg.control_dt_s / self.model.opt.timestep))
        self._ids()
        self.actions = LabActions(self)
        self.reset(seed)

    # ------------------------------------------------------------------ set-up

    def _ids(self) -> None:
        m = self.model
        self._bid = {m.body(i).name: i for i in range(m.nbody)}
        self._eq = {m.equality(i).name.removeprefix("hold_"): i for i in range(m.neq)}
        self._act = {m.actuator(i).name: i for i in range(m.nu)}
        self._tcp = m.site(sc.TCP_SITE).id
        self._balance_adr = m.sensor(sc.BALANCE_SENSOR).adr[0]
        self._pan_mass_g = float(m.body_subtreemass[m.body(sc.PAN_BODY).id]) * 1000.0
        self._base_mass = {name: float(m.body_mass[i]) for name, i in self._bid.items()}
        self._base_inertia = {name: m.body_inertia[i].copy() for name, i in self._bid.items()}
        self._home: dict[str, np.ndarray] = {}

    def reset(self, seed: int | None = None, scenario: str = "ph") -> None:
        """Put the bench back in its starting state for ``scenario`` (``ph``, ``phec``, ``pour``)."""
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.scenario = scenario
        mujoco.mj_resetData(self.model, self.data)
        self.data.eq_active[:] = 0
        self.t_lab = 0.0
        self.holding: str | None = None
        self.balance = Balance(self.rng, BalanceSpec(lag_tau_s=self.profile.balance_lag_tau_s))
        self.meter = WaterQualityMeter(self.rng, slope_fraction=self.profile.ph_slope_fraction, offset_ph=self.profile.ph_offset)
        self.stirring = False
        self._stream_g_s = 0.0
        self.stock_left_ml = {st.reagent: self.cfg.stock_ml for st in self.cfg.scene.stations}
        self.dispensers = {
            st.reagent: Dispenser(st.reagent, self.profile.true_molar(st.reagent), self.rng, bias=self.profile.dispenser_bias)
            for st in self.cfg.scene.stations
            if st.reagent != "water"
        }
        self.vessels: dict[str, Vessel] = {}
        for v in self.cfg.scene.beakers:
            self.vessels[v.name] = Vessel(cfg=v, solution=self._sample(scenario), mixing=self._mixing())
        for v in self.cfg.scene.tubes:
            reagent = next(st.reagent for st in self.cfg.scene.stations if v.name == f"tube_{st.name.removeprefix('station_')}")
            molar = self.dispensers[reagent].molar if reagent in self.dispensers else None
            self.vessels[v.name] = Vessel(cfg=v, stock_reagent=reagent, stock_molar=molar)
        self._sync_masses()
        mujoco.mj_forward(self.model, self.data)
        self._home = {name: self.data.xpos[self._bid[name]].copy() for name in self._graspables()}
        self._hold_arm_at_current()
        # Let everything come to rest on the table and the balance settle before t = 0.
        self._advance(4.0, physics=True)
        self.t_lab = 0.0
        self.balance.tare()

    def _sample(self, scenario: str) -> Solution:
        """The sample at reset: the lab's hidden background buffer in water."""
        return self.profile.sample.make_solution()

    def _mixing(self) -> MixingState:
        return MixingState(MixingParams(stirred_tau_s=self.profile.mixing_stirred_tau_s, unstirred_tau_s=self.profile.mixing_unstirred_tau_s))

    @property
    def profile_id(self) -> str:
        """Names the hidden profile in force (lab, seed, drift so far) without revealing it."""
        return f"{self.profile.lab_id}:{self.profile.seed}:t{self.profile.trial}"

    def _graspables(self) -> list[str]:
        return list(self._eq)

    # ------------------------------------------------------------------ LabInterface

    def clock(self) -> float:
        """Lab time since the last reset, s."""
        return self.t_lab

    def scene_objects(self) -> list[str]:
        return [item["id"] for item in self.inventory()]

    def inventory(self) -> list[dict[str, Any]]:
        """The inventory sheet: what a technician wrote down (labels, capacities), not truth."""
        items: list[dict[str, Any]] = []
        for v in self.cfg.scene.beakers:
            items.append({"id": v.name, "kind": "beaker", "capacity_ml": v.capacity_ml, "radius_m": v.radius_m, "height_m": v.height_m, "location": "balance"})
        for st in self.cfg.scene.stations:
            tube = f"tube_{st.name.removeprefix('station_')}"
            items.append({"id": st.name, "kind": "station", "reagent": st.reagent, "label_molar": st.label_molar, "stock_ml": self.stock_left_ml[st.reagent], "tube": tube})
        for v in self.cfg.scene.tubes:
            reagent = self.vessels[v.name].stock_reagent
            items.append({"id": v.name, "kind": "tube", "capacity_ml": v.capacity_ml, "radius_m": v.radius_m, "height_m": v.height_m, "reagent": reagent, "location": "rack"})
        for t in self.cfg.scene.tools:
            items.append({"id": t.name, "kind": t.name, "location": "holder", "height_m": t.height_m})
        items.append({"id": "rinse_cup", "kind": "rinse_cup"})
        return items

    def robot_limits(self) -> dict[str, Any]:
        return {
            "reach_min": list(self.cfg.scene.reach_min),
            "reach_max": list(self.cfg.scene.reach_max),
            "balance_capacity_g": self.balance.spec.capacity_g,
            "probe_min_immersion_m": 0.012,
            "max_tilt_rad": 2.3,
        }

    def read_sensors(self) -> SensorReadings:
        b = self.balance.reading
        m = self.meter.reading
        return SensorReadings(
            balance_g=b.value_g,
            balance_stable=b.stable,
            ph=m.ph,
            ec_us_cm=m.ec_us_cm if m.ph is not None else None,
            t_lab=self.t_lab,
        )

    def capture_rgbd(self) -> RGBDFrame:
        if not self.cfg.camera:
            raise RuntimeError("this lab was built with camera=False; build it with LabCfg(camera=True)")
        w, h = sc.CAMERA_WIDTH, sc.CAMERA_HEIGHT
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, h, w)
            self._depth_renderer = mujoco.Renderer(self.model, h, w)
            self._depth_renderer.enable_depth_rendering()
        cam = sc.CAMERA
        self._renderer.update_scene(self.data, cam)
        rgb = self._renderer.render().copy()
        self._depth_renderer.update_scene(self.data, cam)
        depth = self._depth_renderer.render().astype(np.float32)
        cam_id = self.model.camera(cam).id
        f = (h / 2) / math.tan(math.radians(self.model.cam_fovy[cam_id]) / 2)
        pose = np.eye(4)
        pose[:3, :3] = self.data.cam_xmat[cam_id].reshape(3, 3)
        pose[:3, 3] = self.data.cam_xpos[cam_id]
        return RGBDFrame(rgb=rgb, depth_m=depth, fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, camera_to_base=pose, t_lab=self.t_lab)

    def execute(self, action: dict[str, Any]) -> ActionResult:
        """Run one atomic action. Never raises for a bad action: it returns a fault."""
        t0 = self.t_lab
        try:
            feedback = self.actions.run(action)
            return ActionResult(True, None, "ok", self._feedback(feedback), self.t_lab - t0)
        except ActionError as exc:
            return ActionResult(False, exc.code, str(exc), self._feedback({}), self.t_lab - t0)

    def _feedback(self, extra: dict[str, Any]) -> dict[str, Any]:
        r = self.read_sensors()
        fb = {
            "gripper": "closed" if self.holding else "open",
            "holding": self.holding,
            "tool_pose": self.tool_pose(),
            "balance_g": r.balance_g,
            "balance_stable": r.balance_stable,
        }
        fb.update(extra)
        return fb

    def scene_mjcf(self) -> str:
        """The compiled scene as MJCF text (recordings attach it)."""
        return self._spec.to_xml()

    def close(self) -> None:
        for r in (self._renderer, self._depth_renderer):
            if r is not None:
                r.close()
        self._renderer = self._depth_renderer = None

    # ------------------------------------------------------------------ simulation core

    def tool_pose(self) -> list[float]:
        """Tool centre point pose from the arm's encoders: [x, y, z, qw, qx, qy, qz]."""
        pos = self.data.site_xpos[self._tcp]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tcp])
        return [round(float(v), 5) for v in (*pos, *quat)]

    def _hold_arm_at_current(self) -> None:
        for name in ("arm_x", "arm_y", "arm_z", "wrist_tilt"):
            j = self.model.joint(name)
            self.data.ctrl[self._act[name]] = self.data.qpos[j.qposadr[0]]

    def set_arm_targets(self, x: float, y: float, z_tcp: float, tilt: float | None = None) -> None:
        """Position set-points of the gantry for a tcp at (x, y, z_tcp)."""
        top = 0.62
        tool_len = 0.12
        self.data.ctrl[self._act["arm_x"]] = x
        self.data.ctrl[self._act["arm_y"]] = y
        self.data.ctrl[self._act["arm_z"]] = z_tcp - top + tool_len
        if tilt is not None:
            self.data.ctrl[self._act["wrist_tilt"]] = tilt

    def _sync_masses(self) -> None:
        """Vessel masses follow their contents, so the balance feels every gram.

        The held vessel keeps the mass it had when grasped until it is put down: changing the
        mass of a body held by a weld destabilises the constraint, and nothing measures what
        the arm carries (the arm has no wrist force sensor).
        """
        for name, v in self.vessels.items():
            if name == self.holding:
                continue
            bid = self._bid[name]
            total_kg = self._base_mass[name] + v.liquid_g / 1000.0
            self.model.body_mass[bid] = total_kg
            # Floor the inertia: a thin tube's axial inertia (~1e-7 kg m^2) welded to the wrist
            # makes the constraint stiff enough to blow up at a 2 ms step.
            self.model.body_inertia[bid] = np.maximum(self._base_inertia[name] * (total_kg / self._base_mass[name]), 2e-5)

    def _load_on_pan_g(self) -> float:
        """Gross load the load cell feels: contact forces plus the impact of a falling stream."""
        fz = float(self.data.sensordata[self._balance_adr + 2])
        return fz / 9.81 * 1000.0 - self._pan_mass_g + self._stream_impact_g()

    def _stream_impact_g(self) -> float:
        from sim.instruments import stream_impact_g

        return stream_impact_g(self._stream_g_s, 0.08) if self._stream_g_s > 0 else 0.0

    def _advance(self, duration_s: float, *, physics: bool = True, on_tick: Any = None) -> None:
        """Let ``duration_s`` of lab time pass in control ticks.

        With ``physics=False`` the arm is at rest and nothing moves, so MuJoCo is not stepped
        (its state would not change): instruments, mixing and the clock still advance. This is
        what keeps long electrode settling waits cheap.
        """
        dt = self.cfg.control_dt_s
        n = max(1, round(duration_s / dt))
        for _ in range(n):
            if on_tick is not None and on_tick(dt) is False:
                break
            if physics:
                mujoco.mj_step(self.model, self.data, nstep=self._substeps)
            self._instrument_tick(dt)

    def _instrument_tick(self, dt: float) -> None:
        self.t_lab += dt
        for v in self.vessels.values():
            if v.solution is not None:
                v.mixing.advance(dt, stirring=self.stirring and self.actions.stir_target == v.cfg.name)
        self.balance.step(self._load_on_pan_g(), dt)
        vessel = self.meter.vessel
        if vessel is not None:
            v = self.vessels[vessel]
            local = v.mixing.local_solution(v.solution)
            self.meter.step(dt, local.ph, local.ec_us_cm)
        else:
            self.meter.step(dt, None, None)

    # ------------------------------------------------------------------ ground truth (tests only)

    def truth(self) -> dict[str, Any]:
        """Simulator ground truth. For tests and benchmarks: the agent never sees this."""
        out: dict[str, Any] = {"t_lab": self.t_lab, "holding": self.holding, "vessels": {}}
        for name, v in self.vessels.items():
            entry: dict[str, Any] = {"liquid_g": v.liquid_g, "pos": self.data.xpos[self._bid[name]].tolist()}
            if v.solution is not None:
                entry.update(ph=v.solution.ph, ec_us_cm=v.solution.ec_us_cm, homogeneity=v.mixing.homogeneity)
            out["vessels"][name] = entry
        for t in self.cfg.scene.tools:
            out.setdefault("tools", {})[t.name] = self.data.xpos[self._bid[t.name]].tolist()
        out["profile_id"] = self.profile_id
        return out

    def clone(self) -> "Lab":
        """An independent copy of this lab in its present state (the console's preview)."""
        other = copy.copy(self)
        other.model = copy.deepcopy(self.model)
        other.data = copy.deepcopy(self.data)
        other._renderer = other._depth_renderer = None
        for attr in ("rng", "balance", "meter", "vessels", "dispensers", "stock_left_ml"):
            setattr(other, attr, copy.deepcopy(getattr(self, attr)))
        other.actions = LabActions(other)
        other.actions.stir_target = self.actions.stir_target
        return other
