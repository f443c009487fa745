"""``BenchPhysics``: what the lab and its actions share, behind public methods.

The MuJoCo model and data of the bench in use, the ids the bench's code looks up (bodies,
actuators, the tool centre point, the balance's load cell), the hand (``sim.grasp.Hand``),
stepping in control ticks with the instruments and the clock, and vessel masses that follow
their contents (what a vessel holds, and liquid moved in and out of it, is
``sim.scenarios.Vessel``'s). ``sim.lab.Lab`` builds and
resets it; ``sim.actions``, ``sim.motion`` and ``sim.pour_controller`` act through it and
nothing else, so none of them reaches into the Lab.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from typing import Any, Callable, Iterator

import mujoco
import numpy as np

from sim import scene as sc
from sim.faults import FaultInjector
from sim.balance import Balance
from sim.grasp import Hand
from sim.instruments import Dispenser, WaterQualityMeter
from sim.pouring import Liquid
from sim.profile import LabProfile
from sim.robot import FINGERS, JOINTS, ArmKinematics
from sim.scenarios import Vessel

LOAD_MEAN_S = 0.5  # window of the load-cell mean used while physics is skipped, s
REST_SPEED = 0.02  # below this (m/s or rad/s) a body counts as at rest (labware standing on the pan
# chatters at up to ~0.01 on its contacts)
REST_LOAD_G = 0.1  # the load-cell mean within this of the load: nothing settling on the pan, g
#: Largest step of an arm set-point within one substep, rad: a wrist servo (kp 2000 N m/rad)
#: then asks 6 N m for it, half its 12 N m limit (``BenchPhysics._step_tick``).
SETPOINT_RAMP_RAD = 0.003
#: The most the hand may turn in one physics step while it holds something, rad. A held body's
#: pose is integrated along a straight line each step while the pads move on the arcs of the
#: arm's joints, and the difference stays in the grip (MuJoCo's friction keeps no memory of
#: where it stuck): a 90 degree pour tilt and back at 1.2 rad/s moved a tube 1.8 mm and the
#: filled 250 mL beaker 2.3 mm along the pads at 4 ms steps, half that at 2 ms, a quarter at
#: 1 ms, whatever the force, friction, impratio or NoSlip. A tick that turns the hand
#: faster is stepped finer; slow turns, carries and an empty hand keep the 4 ms step.
HELD_STEP_MAX_RAD = 0.001
# The model arrays the bench writes while it runs (vessel masses and inertias, fill columns, sleep
# policies, weld poses). ``reset_data`` puts them back as compiled: a model is reused trial after
# trial, and masses or sleep policies read off a used one grew at every scene switch.
# Fixed bodies' positions are written too: a lab assistant moves a station into reach.
MUTABLE_MODEL_FIELDS = ("body_mass", "body_inertia", "body_pos", "geom_size", "geom_pos", "geom_rgba", "tree_sleep_policy", "eq_data")


def model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Copies of the model arrays the bench writes (``MUTABLE_MODEL_FIELDS``)."""
    return {f: getattr(model, f).copy() for f in MUTABLE_MODEL_FIELDS}


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice if it is a run of consecutive integers, else unchanged."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class BenchPhysics:
    """The bench's physical state and the operations on it that the lab's actions need.

    Attributes set by the lab at reset: ``t_lab`` (s), ``holding`` (the object the hand holds,
    or None; ``hand`` says how), ``vessels``, ``balance``, ``meter``, ``dispensers``, ``stock_left_ml``,
    ``stirring`` / ``stir_target`` (the stirred vessel), ``spilled_g`` (liquid that missed its
    target), ``pan_spill_g`` (the part lying on the balance pan), ``stream_impact_g`` (a
    falling stream's force on the pan, as g), ``last_measure`` (the meter's last result),
    ``faults`` / ``fault_log`` (the trial's fault injector and what it did).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    scene: sc.SceneCfg
    profile: LabProfile
    kin: ArmKinematics
    rng: np.random.Generator
    t_lab: float
    holding: str | None
    vessels: dict[str, Vessel]
    balance: Balance
    meter: WaterQualityMeter
    dispensers: dict[str, Dispenser]
    stock_left_ml: dict[str, float]
    spares_left: dict[str, float]
    full_bottle_ml: float
    stirring: bool
    stir_target: str | None = None
    spilled_g: float
    pan_spill_g: float
    stream_impact_g: float
    last_measure: dict[str, Any] | None
    faults: FaultInjector
    fault_log: list[dict[str, Any]]

    # ------------------------------------------------------------------ binding a model

    def bind(self, model: mujoco.MjModel, scene: sc.SceneCfg, control_dt_s: float, compiled: dict[str, np.ndarray] | None = None) -> None:
        """Use ``model`` (of ``scene``) with fresh data; look up the ids the bench needs.

        ``compiled``: ``model_arrays`` of the model as compiled, for a model that earlier trials
        used (default: the model is as compiled now). The model gets them back here and at
        every ``reset_data``.
        """
        self._compiled = model_arrays(model) if compiled is None else compiled
        for f, a in self._compiled.items():
            getattr(model, f)[:] = a
        self.model, self.scene = model, scene
        self.data = mujoco.MjData(model)
        self.control_dt_s = control_dt_s
        m = model
        self._substeps = max(1, round(control_dt_s / m.opt.timestep))
        self._bid = {m.body(i).name: i for i in range(m.nbody)}
        # Weld equalities exist only in the weld reference (``GripCfg.model == "weld"``).
        self._eq = {m.equality(i).name.removeprefix("hold_"): i for i in range(m.neq) if m.equality(i).name.startswith("hold_")}
        self._graspable = frozenset(scene.graspables())
        self._act = {m.actuator(i).name: i for i in range(m.nu)}
        self._arm_act = np.array([self._act[j] for j in JOINTS])
        self._arm_qadr = np.array([m.joint(j).qposadr[0] for j in JOINTS])
        self._arm_dofadr = np.array([m.joint(j).dofadr[0] for j in JOINTS])
        self._jacr = np.zeros((3, m.nv))
        self._ctrl_from: np.ndarray | None = None  # the arm's set-point at the last stepped tick
        self._pan_resting = False  # within ``carrying``: the pan's labware may sleep
        self._finger_qadr = np.array([m.joint(f"{f}_joint").qposadr[0] for f in FINGERS])
        self._tcp = m.site(sc.TCP_SITE).id
        self._balance_adr = m.sensor(sc.BALANCE_SENSOR).adr[0]
        self._pan_mass_g = float(m.body_subtreemass[m.body(sc.PAN_BODY).id]) * 1000.0
        self._base_mass = {name: float(m.body_mass[i]) for name, i in self._bid.items()}
        self._base_inertia = {name: m.body_inertia[i].copy() for name, i in self._bid.items()}
        arm_root = m.body("panda/link0").id
        arm_bodies = {i for i in range(m.nbody) if self._is_under(i, arm_root)}
        self._is_arm_geom = np.array([m.geom_bodyid[g] in arm_bodies and bool(m.geom_contype[g]) for g in range(m.ngeom)])
        self._geom_owner = {g: m.body(m.geom_bodyid[g]).name for g in range(m.ngeom)}
        self._arm_geoms = frozenset(int(g) for g in np.nonzero(self._is_arm_geom)[0])
        self._liquid_geom = {v.name: m.geom(f"{v.name}_liquid").id for v in scene.vessels}
        self._base_policy = m.tree_sleep_policy.copy()
        # Degrees of freedom of the arm (joints and fingers), and of each free body's joint.
        self._arm_dofs = np.array([m.joint(j).dofadr[0] for j in (*JOINTS, *(f"{f}_joint" for f in FINGERS))])
        self._free_adr = {m.body(m.jnt_bodyid[j]).name: (int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])) for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE}
        self._quat = np.zeros(4)
        self._gripper = self._bid["panda/gripper"]
        # Slices where the arm's joints and actuators are contiguous (they are): cheaper than
        # index arrays at every kinematic pose.
        self._arm_qpos_index = _as_slice(self._arm_qadr)
        self._arm_ctrl_index = _as_slice(self._arm_act)
        self._contacts_key: tuple[bytes, str | None] | None = None
        self._contacts_answer: tuple[tuple[str, str], ...] = ()
        self.welds = scene.grip.model == "weld"
        self.hand = Hand(self)

    def _is_under(self, body: int, root: int) -> bool:
        while body != 0:
            if body == root:
                return True
            body = int(self.model.body_parentid[body])
        return False

    def reset_data(self) -> None:
        """MuJoCo's state back to the model's initial one, every weld off; the arrays the bench
        writes (masses, fill columns, sleep policies, weld poses) back as compiled."""
        for f, a in self._compiled.items():
            getattr(self.model, f)[:] = a
        if getattr(self, "fixed_bodies_moved", False):
            # A fixed body's pose is one of MuJoCo's constants: computed again once it is back.
            mujoco.mj_setConst(self.model, self.data)
            self.fixed_bodies_moved = False
        mujoco.mj_resetData(self.model, self.data)
        for eq in self._eq.values():
            self.data.eq_active[eq] = 0
        self.hand.grip = None
        self.model.opt.noslip_iterations = 0
        self._ctrl_from = None
        self._synced: dict[str, tuple[Any, ...]] = {}  # vessel -> contents its mass was set for
        self._load_mean_g: float | None = None

    def start_pose(self, home_q: Any) -> None:
        """Arm at ``home_q`` with open fingers; remembers where every graspable object stands."""
        self.data.qpos[self._arm_qadr] = home_q
        self.data.qpos[self._finger_qadr] = 0.04
        self.hand.set_point(0.04)
        mujoco.mj_forward(self.model, self.data)
        self._home = {name: self.data.xpos[self._bid[name]].copy() for name in self._graspable}
        self.model.tree_sleep_policy[:] = self._base_policy

    # ------------------------------------------------------------------ where things are

    def is_object(self, name: str) -> bool:
        """Whether ``name`` is a body on the bench."""
        return name in self._bid

    def is_graspable(self, name: str) -> bool:
        """Whether the hand can hold ``name`` (labware and tools, not stations or the balance)."""
        return name in self._graspable

    def body_pos(self, name: str) -> np.ndarray:
        """Centre of body ``name`` in the world frame, m (a copy)."""
        return self.data.xpos[self._bid[name]].copy()

    def body_axis(self, name: str) -> np.ndarray:
        """The body's own z axis in the world frame (unit; a copy)."""
        return self.data.xmat[self._bid[name]].reshape(3, 3)[:, 2].copy()

    def site_pos(self, name: str) -> np.ndarray:
        """Position of site ``name``, m (a copy)."""
        return self.data.site(name).xpos.copy()

    def home_pos(self, name: str) -> np.ndarray:
        """Where graspable ``name`` stood at reset, m."""
        return self._home[name]

    def move_fixed_body(self, name: str, xy: tuple[float, float]) -> None:
        """Put a body fixed to the bench (a station) at ``xy``, m; the state of everything else
        is kept (MuJoCo keeps fixed bodies' poses among its constants, computed again here).
        The next ``reset_data`` puts it back where it was compiled."""
        m, d = self.model, self.data
        m.body_pos[m.body(name).id][:2] = xy
        qpos, qvel, act = d.qpos.copy(), d.qvel.copy(), d.act.copy()
        mujoco.mj_setConst(m, d)  # it computes at the reference pose: the state goes back after
        d.qpos[:], d.qvel[:], d.act[:] = qpos, qvel, act
        mujoco.mj_forward(m, d)
        self.fixed_bodies_moved = True

    def set_home(self, name: str, pos: np.ndarray) -> None:
        """Where graspable ``name`` goes back to from now on (someone moved its place), m."""
        self._home[name] = np.asarray(pos, dtype=float).copy()

    def tcp_pos(self) -> np.ndarray:
        """Tool centre point, m (a copy)."""
        return self.data.site_xpos[self._tcp].copy()

    def tcp_yaw(self) -> float:
        """The tool's yaw about the vertical, rad."""
        r = self.data.site_xmat[self._tcp].reshape(3, 3)
        return math.atan2(r[1, 0], r[0, 0])

    def tool_pose(self) -> list[float]:
        """Tool centre point pose from the arm's encoders: [x, y, z, qw, qx, qy, qz]."""
        pos = self.data.site_xpos[self._tcp]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tcp])
        return [round(float(v), 5) for v in (*pos, *quat)]

    def arm_q(self) -> np.ndarray:
        """Measured joint angles, rad."""
        return self.data.qpos[self._arm_qadr].copy()

    # ------------------------------------------------------------------ the arm and the hand

    def hold_arm(self, q: np.ndarray | None = None) -> None:
        """Servo the arm to ``q`` (default: where it is now); the next stepped tick ramps the
        set-point in over its substeps (``_step_tick``)."""
        self.data.ctrl[self._arm_act] = self.arm_q() if q is None else q

    def arm_contacts(self) -> list[tuple[str, str]]:
        """Pairs (arm body, other body) in contact now, excluding what the gripper holds."""
        n = self.data.ncon
        if n == 0:
            return []
        geoms = self.data.contact.geom[:n]
        # Checked every control tick of every motion, and the contacts are nearly always the
        # same few pairs (labware resting on the pan and the table): the answer for the same
        # geom pairs and the same held object is the same list.
        key = (geoms.tobytes(), self.holding)
        if key == self._contacts_key:
            return list(self._contacts_answer)
        out = self._arm_contacts(geoms)
        self._contacts_key, self._contacts_answer = key, tuple(out)
        return out

    def _arm_contacts(self, geoms: np.ndarray) -> list[tuple[str, str]]:
        # A plain loop over the few contacts: with a friction grasp they change every tick (the
        # pads on what they hold), and numpy's per-call cost was most of the work.
        arm, owner, held = self._arm_geoms, self._geom_owner, self.holding
        out = []
        for g1, g2 in geoms.tolist():
            if g1 in arm:
                a, b = g1, g2
            elif g2 in arm:
                a, b = g2, g1
            else:
                continue
            other = owner[b]
            if other != held:
                out.append((owner[a], other))
        return out

    # ------------------------------------------------------------------ kinematic playback

    def only_the_arm_moves(self) -> bool:
        """Whether everything but the arm and what it holds is at rest, and the load cell's
        running mean has caught up with the load (nothing settling on the pan).

        Then a motion through free space can be played back kinematically (``pose_arm``): the
        rest of the bench would not change if it were stepped, and the balance sees the mean
        load, as it does during the waits that skip physics. A friction grasp is stepped: only
        an empty hand (or the weld reference's) is played back.
        """
        if self.holding is not None and not self.welds:
            return False
        return self._rest_at_rest()

    def _rest_at_rest(self) -> bool:
        """Everything but the arm and what it holds is at rest, and the load cell's running mean
        has caught up with the load."""
        v = self.data.qvel.copy()
        v[self._arm_dofs] = 0.0
        if self.holding is not None and self.holding in self._free_adr:
            dof = self._free_adr[self.holding][1]
            v[dof : dof + 6] = 0.0
        if v.size and float(np.max(np.abs(v))) > REST_SPEED:
            return False
        mean = self._load_mean_g
        return mean is not None and abs(mean - self.load_on_pan_g()) < REST_LOAD_G

    def pose_arm(self, q: np.ndarray) -> None:
        """Put the arm at joint angles ``q`` (its servos' set-point too) without stepping, with
        what the hand holds where the weld keeps it (the weld reference: a friction grasp is
        stepped), and find the contacts of that pose.

        The pose is exact (no tracking lag); the contacts are those ``mj_step`` would find at
        it, so ``arm_contacts`` answers as it does between physics steps.
        """
        m, d = self.model, self.data
        d.qpos[self._arm_qpos_index] = q
        d.ctrl[self._arm_ctrl_index] = q
        self._ctrl_from = None
        mujoco.mj_kinematics(m, d)
        if self.holding is not None and self.holding in self._free_adr:
            eq = self._eq[self.holding]
            g = self._gripper
            qadr = self._free_adr[self.holding][0]
            rg = d.xmat[g].reshape(3, 3)
            d.qpos[qadr : qadr + 3] = d.xpos[g] + rg @ m.eq_data[eq, 3:6]
            quat = self._quat
            mujoco.mju_mulQuat(quat, d.xquat[g], m.eq_data[eq, 6:10])
            d.qpos[qadr + 3 : qadr + 7] = quat
            mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)

    def end_pose(self) -> None:
        """Hand a kinematically posed arm back to the physics: at rest where it is."""
        d = self.data
        d.qvel[self._arm_dofs] = 0.0
        if self.holding is not None and self.holding in self._free_adr:
            dof = self._free_adr[self.holding][1]
            d.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(self.model, d)

    def keep_awake_on_pan(self) -> None:
        """Labware standing on the balance pan never sleeps (a sleeping body's contact force
        vanishes from the load cell); anything else may sleep once it is at rest."""
        pan = np.array(self.scene.balance_pos)
        for name in self._graspable:
            bid = self._bid[name]
            tree = int(self.model.body_treeid[bid])
            on_pan = float(np.linalg.norm(self.data.xpos[bid][:2] - pan)) < sc.PAN_RADIUS_M + 0.01 and self.data.xpos[bid][2] > sc.BALANCE_TOP_Z
            never = int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER)
            self.model.tree_sleep_policy[tree] = never if on_pan else self._base_policy[tree]

    # ------------------------------------------------------------------ liquids and masses

    def sync_masses(self) -> None:
        """Vessel masses follow their contents, so the balance feels every gram.

        A held vessel's mass follows its contents too (a pour lightens what the pads hold); in
        the weld reference it keeps its capped mass until it is put down (changing the mass of a
        welded body destabilises the constraint).
        """
        synced = self._synced
        for name, v in self.vessels.items():
            if name == self.holding and self.welds:
                continue
            # The pour controller syncs every tick; a vessel whose contents did not change since
            # its last sync would get the same mass, inertia and fill column again.
            key = (v.liquid_g, v.bulk_liquid, v.stock_reagent)
            if synced.get(name) == key:
                continue
            synced[name] = key
            bid = self._bid[name]
            total_kg = self._base_mass[name] + v.liquid_g / 1000.0
            self.model.body_mass[bid] = total_kg
            # Floor the inertia: a thin tube's axial inertia (~1e-7 kg m^2) welded to the wrist
            # makes the constraint stiff enough to blow up at a 2 ms step.
            self.model.body_inertia[bid] = np.maximum(self._base_inertia[name] * (total_kg / self._base_mass[name]), 2e-5)
            self._show_fill(v)

    def _show_fill(self, v: Vessel) -> None:
        """Resize the visual liquid column to the fill level."""
        gid = self._liquid_geom[v.cfg.name]
        rho = self.liquid_of(v).density_g_ml
        level = min(v.liquid_g / rho * 1e-6 / (math.pi * v.cfg.radius_m**2), v.cfg.height_m)
        half = max(level / 2, 0.0005)
        self.model.geom_size[gid, 1] = half
        self.model.geom_pos[gid, 2] = -v.cfg.height_m / 2 + half + 0.0005
        self.model.geom_rgba[gid, 3] = 0.85 if level > 0.001 else 0.0

    def liquid_of(self, v: Vessel) -> Liquid:
        """Flow properties of what ``v`` holds (this lab's, from the hidden profile)."""
        name = v.bulk_liquid or "water"
        # A trial's liquid that differs from the profile's (a lab variant) overrides it.
        flow = getattr(self, "flow_overrides", {}).get(name) or self.profile.liquids[name]
        density = flow.density_g_ml
        if v.stock_reagent is not None and v.stock_reagent in self.dispensers:
            density = self.dispensers[v.stock_reagent].density_g_ml()
        return dataclasses.replace(flow, name=name, density_g_ml=density)

    # ------------------------------------------------------------------ time

    def load_on_pan_g(self) -> float:
        """Gross load the load cell feels: contact forces, a falling stream's impact, spill."""
        fz = float(self.data.sensordata[self._balance_adr + 2])
        return fz / 9.81 * 1000.0 - self._pan_mass_g + self.stream_impact_g + self.pan_spill_g

    def ticks(self, duration_s: float) -> int:
        """How many control ticks ``advance(duration_s)`` runs (at least one)."""
        return max(1, round(duration_s / self.control_dt_s))

    def advance(self, duration_s: float, *, physics: bool = True, on_tick: Callable[[float], Any] | None = None) -> None:
        """Let ``duration_s`` of lab time pass in control ticks.

        ``on_tick(dt)`` runs before each tick; returning False ends the wait. With
        ``physics=False`` the arm is at rest and nothing moves, so MuJoCo is not stepped (its
        state would not change): instruments, mixing and the clock still advance. This is what
        keeps long electrode settling waits cheap.
        """
        dt = self.control_dt_s
        for _ in range(self.ticks(duration_s)):
            if on_tick is not None and on_tick(dt) is False:
                break
            if physics:
                self._step_tick()
                if self.hand.grip is not None:
                    self.hand.watch()
            self._instrument_tick(dt, stepped=physics and not self._pan_resting)

    @contextlib.contextmanager
    def carrying(self) -> Iterator[None]:
        """Within: a motion carries a friction grasp, stepped; the rest of the bench rests.

        Labware at rest on the pan may sleep meanwhile (a quarter of each step), and the balance
        is fed the settled load's running mean, as during a kinematically played motion; it
        wakes, and weighs, when the motion ends. (Coarser steps while carrying were tried: at
        10 ms a held probe drifted 5 mm along the pads over a measurement, 0.9 mm at 4 ms.)
        """
        if self.hand.grip is None or not self._rest_at_rest():
            yield
            return
        self._pan_resting = True
        self.model.tree_sleep_policy[:] = self._base_policy
        try:
            yield
        finally:
            self._pan_resting = False
            self.keep_awake_on_pan()

    def _step_tick(self) -> None:
        """One control tick of physics. A large change of the arm's set-point is ramped in over
        the first substeps, in increments of at most ``SETPOINT_RAMP_RAD``, as a joint
        controller interpolates between its commands: stepped in at once, 0.01 rad of a turning
        wrist is 20 N m of servo torque against its 12 N m limit, and the clamped servo
        chattered at the limit, tick after tick (a held beaker shook loose)."""
        m, d = self.model, self.data
        idx = self._arm_ctrl_index
        new = d.ctrl[idx].copy()
        prev = self._ctrl_from
        self._ctrl_from = new
        n = self._substeps
        if prev is None or self.welds:
            mujoco.mj_step(m, d, nstep=n)
            return
        turn = float(np.max(np.abs(new - prev)))
        fine = self._held_turn_steps(new - prev) if self.hand.grip is not None and turn > n * HELD_STEP_MAX_RAD else 0
        if fine > n:
            # A held object turned fast: finer steps for this tick (see HELD_STEP_MAX_RAD).
            step = m.opt.timestep
            m.opt.timestep = self.control_dt_s / fine
            try:
                self._ramped_steps(prev, new, turn, fine)
            finally:
                m.opt.timestep = step
            return
        self._ramped_steps(prev, new, turn, n)

    def _held_turn_steps(self, dq: np.ndarray) -> int:
        """Steps this tick needs for the hand to turn at most ``HELD_STEP_MAX_RAD`` in each:
        the hand's turn the set-point change ``dq`` commands, through its rotation Jacobian
        (a carry's joints turn too, but its hand does not: it keeps the coarse step)."""
        m, d = self.model, self.data
        jacr = self._jacr
        mujoco.mj_jacBody(m, d, None, jacr, self._gripper)
        rotation = float(np.linalg.norm(jacr[:, self._arm_dofadr] @ dq))
        return math.ceil(rotation / HELD_STEP_MAX_RAD)

    def _ramped_steps(self, prev: np.ndarray, new: np.ndarray, turn: float, n: int) -> None:
        """``n`` physics steps towards the arm's set-point ``new`` from ``prev`` (``turn``: the
        largest joint change), ramped in over the first steps."""
        m, d, idx = self.model, self.data, self._arm_ctrl_index
        ramp = min(n, math.ceil(turn / SETPOINT_RAMP_RAD))
        for k in range(1, ramp):
            d.ctrl[idx] = prev + (new - prev) * (k / ramp)
            mujoco.mj_step(m, d)
        d.ctrl[idx] = new
        mujoco.mj_step(m, d, nstep=n - max(ramp - 1, 0))

    def _instrument_tick(self, dt: float, *, stepped: bool = True) -> None:
        self.t_lab += dt
        # The load cell's contact force jitters by a few 0.01 g from step to step (a flat
        # cylinder on a flat pan). Keep a 0.5 s running mean of the samples: while physics is
        # skipped, the frozen state stands for that mean, not for the last, random, sample.
        if stepped:
            load = self.load_on_pan_g()
            a = min(1.0, dt / LOAD_MEAN_S)
            self._load_mean_g = load if self._load_mean_g is None else self._load_mean_g + a * (load - self._load_mean_g)
        else:
            load = self._load_mean_g if self._load_mean_g is not None else self.load_on_pan_g()
        for v in self.vessels.values():
            # A fully mixed vessel stays so (h = 1 - 0 * decay = 1): no need to advance it.
            if v.solution is not None and v.mixing.homogeneity < 1.0:
                v.mixing.advance(dt, stirring=self.stirring and self.stir_target == v.cfg.name)
        self.balance.step(load, dt)
        vessel = self.meter.vessel
        if vessel is not None:
            v = self.vessels[vessel]
            local = v.mixing.local_solution(v.solution)
            self.meter.step(dt, local.ph, local.ec_us_cm)
        else:
            self.meter.step(dt, None, None)

    def warnings(self) -> tuple[int, ...]:
        """MuJoCo's warning counters (a change during an action means the physics blew up)."""
        return tuple(int(w.number) for w in self.data.warning)
