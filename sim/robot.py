"""The arm: a Franka Emika Panda (7-DOF, parallel gripper) on the back edge of the bench.

This module knows the arm's kinematics and limits and nothing about labware: it attaches the
Panda to the bench spec, solves inverse kinematics on an arm-only copy of the model (same base
pose, so solutions carry over; damped least squares, ``mink``'s QP where that fails), and turns
Cartesian goals into joint-space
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


#: Damped least squares: weights of the position (1/m) and orientation (1/rad) residuals, as
#: mink's frame task weighs them (costs 1 and 0.5), the damping, and the largest joint step.
_IK_WEIGHTS = np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
_IK_DAMPING = 1e-6
_IK_MAX_STEP_RAD = 0.4


class ArmKinematics:
    """Inverse kinematics of the Panda on an arm-only model: damped least squares, with
    ``mink``'s QP for what that does not solve.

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
        self._dofs = np.array([self.model.joint(j).dofadr[0] for j in JOINTS])
        self._jac = np.zeros((6, self.model.nv))
        self._quats = (np.zeros(4), np.zeros(4), np.zeros(4))
        self._damping = _IK_DAMPING * np.eye(6)
        self.base = np.array(cfg.base_pos) + np.array([0.0, 0.0, 0.333])  # shoulder, m

    def _mink(self) -> tuple:
        """mink (and its QP solvers and scipy, ~1.4 s of imports) loads only when damped least
        squares first fails (near joint limits, out of reach): most trials never load it."""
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
        pos = np.asarray(pos, dtype=float)
        rot = np.asarray(rot, dtype=float)
        facing = self._facing(pos)
        # Damped least squares first (a few ~20 us iterations); mink's QP, slower, for what it
        # does not solve (near joint limits), so everything mink reached stays reachable.
        for start in (np.asarray(seed, dtype=float), facing, READY_Q):
            q = self._dls(pos, rot, start, iters, tol_m, tol_rad)
            if q is not None:
                return q
        return self._solve_mink(pos, rot, seed, iters=iters, tol_m=tol_m, tol_rad=tol_rad)

    def _facing(self, pos: np.ndarray) -> np.ndarray:
        """The ready posture turned toward ``pos`` (a seed)."""
        facing = READY_Q.copy()
        d = np.asarray(pos[:2]) - np.asarray(self.cfg.base_pos[:2])
        facing[0] = (math.atan2(d[1], d[0]) - self.cfg.base_yaw + math.pi) % (2 * math.pi) - math.pi
        return facing

    def _dls(self, pos: np.ndarray, rot: np.ndarray, start: np.ndarray, iters: int, tol_m: float, tol_rad: float) -> np.ndarray | None:
        """Damped least-squares IK from ``start`` within the joint limits, or None."""
        m, d = self.model, self.data
        lo, hi = self.lower + 1e-4, self.upper - 1e-4
        q = np.clip(start, lo, hi)
        jac = self._jac
        quat, quat_t, dq_rot = self._quats
        mujoco.mju_mat2Quat(quat_t, rot.flatten())
        err = np.empty(6)
        for _ in range(iters):
            d.qpos[self._qadr] = q
            mujoco.mj_kinematics(m, d)
            err[:3] = pos - d.site_xpos[self._tcp]
            mujoco.mju_mat2Quat(quat, d.site_xmat[self._tcp])
            # Rotation error as a world-frame rotation vector: log(target * current^-1).
            mujoco.mju_negQuat(quat, quat)
            mujoco.mju_mulQuat(dq_rot, quat_t, quat)
            mujoco.mju_quat2Vel(err[3:], dq_rot, 1.0)
            if math.sqrt(err[0] ** 2 + err[1] ** 2 + err[2] ** 2) < tol_m and math.sqrt(err[3] ** 2 + err[4] ** 2 + err[5] ** 2) < tol_rad:
                return q
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, jac[:3], jac[3:], self._tcp)
            j = jac[:, self._dofs] * _IK_WEIGHTS[:, None]
            step = j.T @ np.linalg.solve(j @ j.T + self._damping, err * _IK_WEIGHTS)
            norm = float(np.max(np.abs(step)))
            if norm > _IK_MAX_STEP_RAD:
                step *= _IK_MAX_STEP_RAD / norm
            q = np.clip(q + step, lo, hi)
        return None

    def _solve_mink(self, pos: np.ndarray, rot: np.ndarray, seed: np.ndarray, *, iters: int, tol_m: float, tol_rad: float) -> np.ndarray:
        """mink's QP from ``seed``, the facing and the ready posture (what ``solve`` was before)."""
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
        p0, r0 = self.fk(q_start)
        dist = float(np.linalg.norm(goal - p0))
        # The turn from the start's orientation to the goal's, as a world-frame rotation vector.
        q0, qg, delta = np.zeros(4), np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(q0, r0.flatten())
        mujoco.mju_mat2Quat(qg, np.asarray(rot_goal, dtype=float).flatten())
        inv0 = np.zeros(4)
        mujoco.mju_negQuat(inv0, q0)
        mujoco.mju_mulQuat(delta, qg, inv0)
        turn = np.zeros(3)
        mujoco.mju_quat2Vel(turn, delta, 1.0)
        ang = float(np.linalg.norm(turn))
        n = max(1, int(math.ceil(max(dist / step_m, ang / 0.25))))
        qs = [np.asarray(q_start, dtype=float)]
        part, quat, mat = np.zeros(4), np.zeros(4), np.zeros(9)
        for i in range(1, n + 1):
            s = i / n
            if ang > 0:
                mujoco.mju_axisAngle2Quat(part, turn / ang, ang * s)
            else:
                part[:] = (1.0, 0.0, 0.0, 0.0)
            mujoco.mju_mulQuat(quat, part, q0)
            mujoco.mju_quat2Mat(mat, quat)
            qs.append(self.solve(p0 + s * (goal - p0), mat.reshape(3, 3).copy(), qs[-1]))
        wp = np.array(qs)
        joint_time = float(np.sum(np.max(np.abs(np.diff(wp, axis=0)) / (JOINT_SPEED_RAD_S * SPEED_MARGIN), axis=1)))
        # Smoothstep peaks at 1.5x its mean speed: stretch to stay within the margin.
        duration = max(1.5 * joint_time, min_duration_s)
        return JointTrajectory(wp, duration)
