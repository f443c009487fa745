"""Arm motions on the bench: joint trajectories on the servos, stopped by the first collision.

Motions are joint-space trajectories from IK (``sim.robot``) executed on the arm's position
servos through ``BenchPhysics``; a contact between the arm and anything but what it holds stops
the motion and is reported as ``motion.collision``, and so does the hand losing its hold
(``object.dropped``) or the held object slipping in it (``grasp.slipped``, ``sim.grasp``).
``ActionError`` is how the robot and the instruments report a fault; ``Lab.execute`` turns it
into a faulted ``ActionResult``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.faults import FaultKind
from sim.physics import BenchPhysics
from sim.robot import JOINT_SPEED_RAD_S, SPEED_MARGIN, JointTrajectory, Unreachable, tool_rotation

ARM_SPEED_M_S = 0.25  # tcp speed limit for lab work (Franka allows 1.7 m/s; glassware does not)
TRACKING_TOLERANCE_M = 0.01
SAFE_Z = 0.30  # transit height of the tcp, m


class ActionError(Exception):
    """A fault reported by the robot or an instrument.

    Attributes:
        code: Machine-readable fault code (``grasp.missed``).
        feedback: What the hardware reported before the fault (merged into the result).
    """

    def __init__(self, code: str, message: str, feedback: dict[str, Any] | None = None):
        super().__init__(message)
        self.code = code
        self.feedback = feedback or {}


class Motion:
    """Straight lines, transits at a safe height and parking, on one bench's physics."""

    def __init__(self, physics: BenchPhysics) -> None:
        self.physics = physics

    def follow(self, traj: Any, *, on_tick: Any = None) -> None:
        """Run a joint trajectory on the servos, stopping at the first collision."""
        ph = self.physics
        hit: list[tuple[str, str]] = []
        # Contacts that exist before the motion (the arm resting where a collision stopped it)
        # do not stop it again: that is how the agent backs out.
        already = set(ph.arm_contacts())
        duration = traj.duration_s + 0.25
        # Every tick's set-point at once (the same times, accumulated tick by tick, and the same
        # values as traj.at gives one by one).
        times, t = [], 0.0
        for _ in range(ph.ticks(duration)):
            t += ph.control_dt_s
            times.append(t)
        setpoints = traj.at_many(times) if hasattr(traj, "at_many") else [traj.at(t) for t in times]
        done = [0]
        if on_tick is None and ph.only_the_arm_moves():
            # Ticks whose set-point differs from the last one's (the 0.25 s hold repeats its pose).
            moved = np.ones(len(setpoints), dtype=bool)
            if len(setpoints) > 1:
                moved[1:] = np.any(np.asarray(setpoints[1:]) != np.asarray(setpoints[:-1]), axis=1)
            moved = moved.tolist()

            # Nothing else moves: play the motion back kinematically, checking the same contacts
            # at every tick's pose; the first one stops it and the physics takes the arm there.
            def posed(dt: float) -> bool:
                contacts = ph.arm_contacts()
                if contacts:
                    contacts = [c for c in contacts if c not in already]
                if contacts:
                    hit.extend(contacts)
                    return False
                if moved[done[0]]:
                    ph.pose_arm(setpoints[done[0]])
                done[0] += 1
                return True

            ph.advance(duration, physics=False, on_tick=posed)
            ph.end_pose()
            if hit:
                ph.hold_arm()
            self._stop_on(hit)
            return

        hand = ph.hand

        def tick(dt: float) -> bool:
            contacts = ph.arm_contacts()
            if contacts:
                contacts = [c for c in contacts if c not in already]
            if contacts:
                hit.extend(contacts)
                ph.hold_arm()
                return False
            if hand.grip is not None and (hand.dropped() or hand.slipped()):
                ph.hold_arm()  # the hand felt it: stop where the arm is
                return False
            ph.hold_arm(setpoints[done[0]])
            done[0] += 1
            if on_tick is not None:
                on_tick(dt)
            return True

        with ph.carrying():
            ph.advance(duration, on_tick=tick)
        self._stop_on(hit)
        self.check_grip()

    def check_grip(self) -> None:
        """Raise what the hand felt while it held something: a drop, or a slip in the hand.

        A drop leaves the hand empty and the object where it fell (an open vessel spills what
        it held); after a slip the object is still in the hand, and the next motion measures
        slip from where it sits now.
        """
        hand = self.physics.hand
        if hand.grip is None:
            return
        if hand.dropped():
            self.drop("the pads lost it")
        if hand.slipped():
            fb = {"slipped": hand.grip.obj, "grip_force_n": round(hand.grip.force_n, 2), **hand.slip_feedback()}
            hand.rebase()
            raise ActionError("grasp.slipped", f"{fb['slipped']} moved {fb['slip_mm']:.1f} mm and turned {fb['turned_deg']:.1f} deg in the hand; put it down and grasp it again (with more force)", fb)

    def drop(self, how: str) -> None:
        """The held object has left the hand: let the physics take it down, then raise."""
        ph = self.physics
        held = ph.holding
        opening = ph.hand.opening_m()
        force = None if ph.hand.grip is None else round(ph.hand.grip.force_n, 2)
        ph.hand.let_go()
        v = ph.vessels.get(held)
        if v is not None and v.liquid_g > 0:
            # A falling open vessel loses what it held.
            ph.spilled_g += v.liquid_g
            v.remove_liquid(v.liquid_g)
        ph.sync_masses()
        ph.hold_arm()
        ph.advance(1.0)
        ph.keep_awake_on_pan()
        raise ActionError("object.dropped", f"{held} fell from the gripper ({how}); find it with the camera before grasping again", {"dropped": held, "opening_m": round(opening, 4), "grip_force_n": force})

    def _stop_on(self, hit: list[tuple[str, str]]) -> None:
        """After a motion: the first collision, if any, as a fault (the arm held where it is)."""
        if hit:
            self.physics.advance(0.2)
            arm_part, other = hit[0]
            raise ActionError("motion.collision", f"the arm ({arm_part.removeprefix('panda/')}) hit {other}; the motion was stopped", {"collision": [arm_part, other]})

    def move_linear(self, goal: np.ndarray, tilt: float = 0.0, yaw: float | None = None) -> None:
        """Straight-line tcp motion at up to ARM_SPEED_M_S, tool down (tilted by ``tilt``)."""
        ph = self.physics
        yaw = ph.tcp_yaw() if yaw is None else yaw
        start = ph.tcp_pos()
        dist = float(np.linalg.norm(goal - start))
        try:
            traj = ph.kin.line(ph.arm_q(), goal, tool_rotation(tilt, yaw), min_duration_s=1.5 * dist / ARM_SPEED_M_S)
        except Unreachable as exc:
            raise ActionError("motion.unreachable", f"{exc}; choose a target within robot_limits()['reach_envelope']") from None
        self.follow(traj)
        err = float(np.linalg.norm(ph.tcp_pos() - goal))
        if err > TRACKING_TOLERANCE_M:
            raise ActionError("motion.tracking", f"arm stopped {err * 1000:.0f} mm from its target (collision or overload)")

    def transit(self, xy: np.ndarray, z: float, *, yaw: float | None = None, check_reach: bool = True) -> None:
        """Lift to the transit height, travel, descend. Reach is checked before the arm moves.

        ``yaw`` turns the hand about the vertical (default: the base's azimuth of the goal).
        """
        ph = self.physics
        goal = np.array([xy[0], xy[1], z], dtype=float)
        yaw = ph.kin.natural_yaw(goal) if yaw is None else yaw
        if check_reach and not ph.kin.reachable(goal, yaw=yaw):
            raise ActionError("motion.unreachable", f"target {np.round(goal, 3).tolist()} m is out of the arm's reach; see robot_limits()['reach_envelope']")
        here = ph.tcp_pos()
        if here[2] < SAFE_Z - 0.01:
            self.move_linear(np.array([here[0], here[1], SAFE_Z]))
        self.maybe_drop()
        self.move_linear(np.array([xy[0], xy[1], SAFE_Z]), yaw=yaw)
        if abs(z - SAFE_Z) > 1e-4:
            self.move_linear(goal, yaw=yaw)

    def lift(self, xy: np.ndarray) -> None:
        """Straight up (or down) to the transit height above ``xy``."""
        self.move_linear(np.array([xy[0], xy[1], SAFE_Z]))

    def park(self) -> None:
        """Joint-space move to the parked pose, folded back over the base: out of the camera's
        view of the labware, so the next frame sees the bench unobstructed."""
        ph = self.physics
        home = np.asarray(ph.scene.arm.home_q, dtype=float)
        q = ph.arm_q()
        if np.max(np.abs(home - q)) < 1e-3:
            return
        waypoints = np.array([q, home])
        traj = JointTrajectory(waypoints, 1.5 * float(np.max(np.abs(home - q) / (JOINT_SPEED_RAD_S * SPEED_MARGIN))))
        self.follow(traj)

    def maybe_drop(self) -> None:
        """Fault: the carried object slips out of the gripper while the arm travels (the
        fingers open: the injected fault a bench would call a gripper glitch)."""
        ph = self.physics
        held = ph.holding
        if held is None or not ph.faults.check(FaultKind.DROPPED_OBJECT, f"carry {held}"):
            return
        ph.fault_log.append({"kind": FaultKind.DROPPED_OBJECT.value, "object": held, "t_lab": ph.t_lab})
        self.drop("the gripper opened")
