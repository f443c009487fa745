"""The Panda's kinematics: IK accuracy, joint and speed limits of planned motions."""

import numpy as np
import pytest

from sim.robot import JOINT_SPEED_RAD_S, READY_Q, ArmCfg, ArmKinematics, Unreachable, tool_rotation


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics(ArmCfg())


@pytest.mark.parametrize("point", [[0.0, 0.0, 0.13], [-0.32, 0.12, 0.09], [0.22, -0.12, 0.17], [0.3, 0.1, 0.35]])
def test_ik_puts_the_tcp_where_asked_tool_down(kin, point):
    p = np.array(point)
    rot = tool_rotation(0.0, kin.natural_yaw(p))
    q = kin.solve(p, rot, READY_Q)
    pos, r = kin.fk(q)
    assert np.linalg.norm(pos - p) < 5e-4
    assert np.degrees(np.arccos(np.clip((np.trace(r.T @ rot) - 1) / 2, -1, 1))) < 0.5
    assert np.all(q >= kin.lower - 1e-9) and np.all(q <= kin.upper + 1e-9)


def test_unreachable_pose_raises_with_the_distance_short(kin):
    with pytest.raises(Unreachable, match="mm short"):
        kin.solve(np.array([0.0, -0.6, 0.05]), tool_rotation(), READY_Q)


def test_planned_line_respects_joint_speed_limits_and_ends_at_rest(kin):
    start = kin.solve(np.array([-0.3, 0.1, 0.3]), tool_rotation(0.0, kin.natural_yaw(np.array([-0.3, 0.1, 0.3]))), READY_Q)
    goal = np.array([0.25, -0.05, 0.3])
    traj = kin.line(start, goal, tool_rotation(0.0, kin.natural_yaw(goal)))
    dt = 0.002
    ts = np.arange(0.0, traj.duration_s + dt, dt)
    qs = np.array([traj.at(t) for t in ts])
    speed = np.abs(np.diff(qs, axis=0)) / dt
    assert np.all(speed.max(axis=0) <= JOINT_SPEED_RAD_S * 1.001)
    assert np.all(speed[:3] < 0.05) and np.all(speed[-3:] < 0.05)
    assert np.linalg.norm(kin.fk(qs[-1])[0] - goal) < 1e-3
    # The tcp follows the straight line to within a few mm between the IK waypoints.
    p0 = kin.fk(qs[0])[0]
    for q in qs[:: len(qs) // 10]:
        p = kin.fk(q)[0]
        along = np.dot(p - p0, goal - p0) / np.dot(goal - p0, goal - p0)
        assert np.linalg.norm(p - (p0 + along * (goal - p0))) < 0.005


def test_damped_least_squares_reaches_what_minks_qp_reaches(kin):
    """The fast solver with mink as its fallback: a pose is reachable exactly when mink alone
    reaches it (on points all over the bench's reach box, tool down and tilted to pour)."""
    rng = np.random.default_rng(7)
    points = np.column_stack([rng.uniform(-0.46, 0.46, 40), rng.uniform(-0.16, 0.34, 40), rng.uniform(0.0, 0.42, 40)])
    for i, p in enumerate(points):
        rot = tool_rotation(1.2 if i % 4 == 0 else 0.0, kin.natural_yaw(p))
        try:
            kin._solve_mink(p, rot, READY_Q, iters=60, tol_m=3e-4, tol_rad=3e-3)
            by_mink = True
        except Unreachable:
            by_mink = False
        try:
            q = kin.solve(p, rot, READY_Q)
        except Unreachable:
            assert not by_mink, p
            continue
        pos, _ = kin.fk(q)
        assert np.linalg.norm(pos - p) < 3e-4
        assert np.all(q >= kin.lower) and np.all(q <= kin.upper)


def test_a_line_is_solved_without_mink(kin, monkeypatch):
    """Waypoints a few cm apart converge in a few least-squares steps: mink is never asked."""
    q = kin.solve(np.array([0.1, 0.1, 0.3]), tool_rotation(0.0, kin.natural_yaw(np.array([0.1, 0.1, 0.3]))), READY_Q)

    def no_mink(*a, **kw):
        raise AssertionError("mink was asked")

    monkeypatch.setattr(kin, "_solve_mink", no_mink)
    goal = np.array([-0.2, 0.05, 0.12])
    traj = kin.line(q, goal, tool_rotation(0.0, kin.natural_yaw(goal)))
    pos, _ = kin.fk(traj.waypoints[-1])
    assert np.linalg.norm(pos - goal) < 3e-4
