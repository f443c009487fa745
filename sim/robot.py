"""The arm: a Franka Emika Panda (7-DOF, parallel gripper) on the back edge of the bench.

This module knows the arm's kinematics and limits and nothing about labware: it attaches the
Panda to the bench spec, solves inverse kinematics with ``mink`` on an arm-only copy of the model
(same base pose, so solutions carry over), and turns Cartesian goals into joint-space
trajectories that respect Franka's joint position and speed limits. The Lab executes them on the
position actuators and reports collisions and tracking errors as faults.

Frames: world = bench frame (origin at the table-top centre, z up). The tool centre point
``tcp`` sits between the fingertips; "tool down" means its z axis points to the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

ASSET = Path(__file__).parent / "assets" / "panda" / "panda.xml"
PREFIX = "panda/"
JOINTS = tuple(f"{PREFIX}joint{i}" for i in range(1, 8))
FINGERS = (f"{PREFIX}finger_left", f"{PREFIX}finger_right")
GRIPPER_BODY = f"{PREFIX}gripper"
TCP_SITE = f"{PREFIX}tcp"

#: Franka's published joint speed limits, rad/s.
JOINT_SPEED_RAD_S = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
#: We plan at this share of the limits: the position servo needs head-room to track.
SPEED_MARGIN = 0.5
#: A nominal, elbow-up posture that IK falls back to as a seed.
READY_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])

_R_DOWN = np.diag([1.0, -1.0, -1.0])


class Unreachable(Exception):
    """No joint configuration within limits puts the tcp at the requested pose."""


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def tilt_rotation(tilt: float) -> np.ndarray:
    """The pouring tilt: a turn by ``tilt`` about the world -y axis, so a held vessel's top
    leans toward -x. The Panda standing at the back edge reaches 2.3 rad this way (leaning
    toward the operator it manages only ~1.3 rad before joint 6 runs out)."""
    return rot_y(-tilt)


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@dataclass(kw_only=True)
class ArmCfg:
    """Where the arm stands.

    Attributes:
        base_pos: Base (link0) position on the bench, m.
        base_yaw: Heading of the base's x axis, rad (-pi/2: facing the operator, -y).
        home_q: Joint angles of the parked pose, rad (folded back over the base so that the arm
            does not hang over labware in the camera's view).
    """

    base_pos: tuple[float, float, float] = (0.0, 0.56, 0.0)
    base_yaw: float = -math.pi / 2
    home_q: tuple[float, ...] = (0.0, -0.9, 0.0, -2.75, 0.0, 1.95, 0.785)

    @property
    def base_quat(self) -> list[float]:
        return [math.cos(self.base_yaw / 2), 0.0, 0.0, math.sin(self.base_yaw / 2)]


def attach_arm(spec: mujoco.MjSpec, cfg: ArmCfg) -> None:
    """Add the Panda (bodies, actuators) to the bench spec at ``cfg.base_pos``."""
    arm = mujoco.MjSpec.from_file(str(ASSET))
    for body in arm.bodies:
        # Gravity compensation, as Franka's controller does: the position servo then only has
        # to fight inertia and whatever the gripper carries.
        body.gravcomp = 1.0
    frame = spec.worldbody.add_frame(pos=list(cfg.base_pos), quat=cfg.base_quat)
    spec.attach(arm, frame=frame, prefix=PREFIX)


def tool_rotation(tilt: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """Orientation of a tool-down tcp turned by ``yaw`` about z, then tilted by ``tilt`` with
    :func:`tilt_rotation` (that is how it pours)."""
    return tilt_rotation(tilt) @ rot_z(yaw) @ _R_DOWN


@dataclass
class JointTrajectory:
    """Joint-space waypoints with a smooth time law along them.

    ``q(t)`` runs through ``waypoints`` piecewise linearly in a path parameter that follows a
    smoothstep in time, so it starts and ends at rest. ``duration_s`` is long enough for every
    joint to stay within ``SPEED_MARGIN`` of Franka's speed limit at the smoothstep's peak.
    """

    waypoints: np.ndarray  # (N, 7)
    duration_s: float
    _cum: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        seg = np.abs(np.diff(self.waypoints, axis=0)) / (JOINT_SPEED_RAD_S * SPEED_MARGIN)
        cost = seg.max(axis=1) if len(seg) else np.zeros(0)
        self._cum = np.concatenate([[0.0], np.cumsum(cost)])

    def at(self, t: float) -> np.ndarray:
        """Joint set-point at time ``t`` since the start, rad."""
        if self.duration_s <= 0 or self._cum[-1] <= 0:
            return self.waypoints[-1]
        a = min(max(t / self.duration_s, 0.0), 1.0)
        s = a * a * (3 - 2 * a) * self._cum[-1]
        i = int(np.searchsorted(self._cum, s, side="right") - 1)
        i = min(max(i, 0), len(self.waypoints) - 2)
        span = self._cum[i + 1] - self._cum[i]
        f = 0.0 if span <= 0 else (s - self._cum[i]) / span
        return self.waypoints[i] + f * (self.waypoints[i + 1] - self.waypoints[i])

    def at_many(self, ts: np.ndarray) -> np.ndarray:
        """``at`` for each time of ``ts`` (s), shape (len(ts), 7): the same IEEE operations in the
        same order, element by element, so every row equals ``at(t)`` bit for bit. A motion asks
        for all its control ticks' set-points at once instead of one call per tick."""
        ts = np.asarray(ts, dtype=float)
        if self.duration_s <= 0 or self._cum[-1] <= 0:
            return np.repeat(self.waypoints[-1][None, :], len(ts), axis=0)
        a = np.minimum(np.maximum(ts / self.duration_s, 0.0), 1.0)
        s = a * a * (3 - 2 * a) * self._cum[-1]
        i = np.searchsorted(self._cum, s, side="right") - 1
        i = np.minimum(np.maximum(i, 0), len(self.waypoints) - 2)
        span = self._cum[i + 1] - self._cum[i]
        safe = np.where(span <= 0, 1.0, span)
        f = np.where(span <= 0, 0.0, (s - self._cum[i]) / safe)
        w0 = self.waypoints[i]
        return w0 + f[:, None] * (self.waypoints[i + 1] - w0)


class ArmKinematics:
    """Inverse kinematics of the Panda with ``mink`` on an arm-only model.

    Args:
        cfg: Where the arm stands (must match the bench it drives).
    """

    def __init__(self, cfg: ArmCfg) -> None:
        self.cfg = cfg
        spec = mujoco.MjSpec()
        attach_arm(spec, cfg)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._ik: tuple | None = None  # mink's configuration and tasks, built on first use
        self._qadr = np.array([self.model.joint(j).qposadr[0] for j in JOINTS])
        self.lower = self.model.jnt_range[[self.model.joint(j).id for j in JOINTS], 0].copy()
        self.upper = self.model.jnt_range[[self.model.joint(j).id for j in JOINTS], 1].copy()
        self._tcp = self.model.site(TCP_SITE).id
        self.base = np.array(cfg.base_pos) + np.array([0.0, 0.0, 0.333])  # shoulder, m

    def _mink(self) -> tuple:
        """mink (and its QP solvers and scipy, ~1.4 s of imports) loads at the first IK solve,
        not when the lab starts: a process reaches its first physics step without it."""
        import mink

        if self._ik is None:
            self._ik = (
                mink.Configuration(self.model),
                mink.FrameTask(TCP_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3),
                mink.PostureTask(self.model, cost=1e-4),
                [mink.ConfigurationLimit(self.model)],
            )
        return (mink, *self._ik)

    def natural_yaw(self, point: np.ndarray) -> float:
        """Yaw of a tool-down grasp that keeps the wrist near mid-range: the base's azimuth."""
        d = np.asarray(point[:2]) - np.asarray(self.cfg.base_pos[:2])
        return float(math.atan2(d[1], d[0]))

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """tcp position (m) and rotation matrix for joint angles ``q``."""
        self.data.qpos[self._qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._tcp].copy(), self.data.site_xmat[self._tcp].reshape(3, 3).copy()

    def solve(self, pos: np.ndarray, rot: np.ndarray, seed: np.ndarray, *, iters: int = 60, tol_m: float = 3e-4, tol_rad: float = 3e-3) -> np.ndarray:
        """Joint angles (rad) that put the tcp at ``pos`` with orientation ``rot``.

        Tries ``seed`` first, then the ready posture. Raises ``Unreachable`` if neither
        converges within joint limits.
        """
        mink, cfg, task, posture, limits = self._mink()
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(np.asarray(rot)), np.asarray(pos, dtype=float))
        task.set_target(target)
        last_err = None
        # Seeds: the caller's (continuity), then the ready posture turned toward the target.
        facing = READY_Q.copy()
        d = np.asarray(pos[:2]) - np.asarray(self.cfg.base_pos[:2])
        facing[0] = (math.atan2(d[1], d[0]) - self.cfg.base_yaw + math.pi) % (2 * math.pi) - math.pi
        for start in (np.asarray(seed, dtype=float), facing, READY_Q):
            q = self.model.qpos0.copy()
            q[self._qadr] = np.clip(start, self.lower + 1e-4, self.upper - 1e-4)
            cfg.update(q)
            posture.set_target(q)
            for _ in range(iters):
                err = task.compute_error(cfg)
                if np.linalg.norm(err[:3]) < tol_m and np.linalg.norm(err[3:]) < tol_rad:
                    return cfg.q[self._qadr].copy()
                vel = mink.solve_ik(cfg, [task, posture], 1.0, "daqp", damping=1e-5, limits=limits)
                cfg.integrate_inplace(vel, 1.0)
            last_err = err
        assert last_err is not None
        raise Unreachable(f"tcp pose at {np.round(pos, 3).tolist()} m is out of reach ({np.linalg.norm(last_err[:3]) * 1000:.0f} mm short)")

    def reachable(self, point: np.ndarray, tilt: float = 0.0, yaw: float | None = None) -> bool:
        """Whether a tool-down tcp (tilted by ``tilt``, turned by ``yaw``, default the natural
        yaw) can reach ``point`` (m)."""
        point = np.asarray(point, dtype=float)
        yaw = self.natural_yaw(point) if yaw is None else yaw
        try:
            self.solve(point, tool_rotation(tilt, yaw), READY_Q)
        except Unreachable:
            return False
        return True

    def line(self, q_start: np.ndarray, goal: np.ndarray, rot_goal: np.ndarray, *, step_m: float = 0.04, min_duration_s: float = 0.0) -> JointTrajectory:
        """A joint trajectory whose tcp follows the straight line to ``goal`` (m).

        IK at Cartesian waypoints every ``step_m``, each seeded by the last, so the arm does not
        swing through an unexpected posture between them; orientation interpolates on SO(3).
        """
        mink = self._mink()[0]
        p0, r0 = self.fk(q_start)
        dist = float(np.linalg.norm(goal - p0))
        rot_delta = mink.SO3.from_matrix(rot_goal) @ mink.SO3.from_matrix(r0).inverse()
        ang = float(np.linalg.norm(rot_delta.log()))
        n = max(1, int(math.ceil(max(dist / step_m, ang / 0.25))))
        qs = [np.asarray(q_start, dtype=float)]
        for i in range(1, n + 1):
            s = i / n
            rot = (mink.SO3.exp(rot_delta.log() * s) @ mink.SO3.from_matrix(r0)).as_matrix()
            qs.append(self.solve(p0 + s * (goal - p0), rot, qs[-1]))
        wp = np.array(qs)
        joint_time = float(np.sum(np.max(np.abs(np.diff(wp, axis=0)) / (JOINT_SPEED_RAD_S * SPEED_MARGIN), axis=1)))
        # Smoothstep peaks at 1.5x its mean speed: stretch to stay within the margin.
        duration = max(1.5 * joint_time, min_duration_s)
        return JointTrajectory(wp, duration)
