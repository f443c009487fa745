"""A tube that slips (the ``wet_tube`` variant): the hand's fault is how the agent finds out, a
harder grip within the datasheet is the way round it, and LabEvolver keeps the grip that held."""

from __future__ import annotations

import pytest

from agents.evolution.recoveries import grip_that_held
from agents.goals import Goal
from agents.loop.trajectory import ActionRecord, Trajectory
from agents.policies.planner.policy import GRIP_BOOST, slip_boost

GRIPPER = {"max_force_n": 70.0, "default_force_n": 20.0, "pad_friction": 0.8, "pad_torsion_m": 0.004, "carry_accel_g": 0.5}


class _Obj:
    liquid_mass_g = 0.0


class _State:
    def obj(self, name):
        return _Obj()


class _Ctx:
    limits = {"gripper": GRIPPER}
    inventory = {"tube_acid": {"kind": "tube", "mass_g": 6.0, "height_m": 0.1}, "beaker": {"kind": "beaker", "mass_g": 62.0}}
    state = _State()


def test_a_tube_that_slid_out_of_a_5_n_grip_is_gripped_as_hard_as_its_friction_bound_asks():
    # 6 g with a carry's 0.5 g slid from 5 N a pad: friction at most 0.0088, not the sheet's 0.8.
    boost = slip_boost("tube_acid", {"slipped": "tube_acid", "grip_force_n": 5.0}, _Ctx())
    assert boost == pytest.approx(0.8 / (0.006 * 9.81 * 1.5 / 10.0), rel=1e-6)
    assert 5.0 * boost > 70.0  # the planner caps it at the hand's continuous force
    # A heavy load that slipped at a grip its weight explains is only boosted by GRIP_BOOST.
    assert slip_boost("beaker", {"slipped": "beaker", "grip_force_n": 0.5}, _Ctx()) == GRIP_BOOST
    assert slip_boost("tube_acid", {"slipped": "tube_acid"}, _Ctx()) == GRIP_BOOST  # no force reported: the plain boost


def _rec(step, act, ok, fb):
    return ActionRecord(step=step, action=act, ok=ok, feedback=fb)


def test_the_grip_that_held_after_a_slip_is_read_off_the_trajectory():
    grasp = lambda f: {"action": "grasp", "args": {"object": "tube_acid", "force_n": f}}  # noqa: E731
    traj = Trajectory(trial_id="t", goal=Goal(task="ph", target_ph=5.0))
    traj.actions = [_rec(1, grasp(5.0), False, {"fault": "grasp.slipped", "slipped": "tube_acid", "grip_force_n": 5.0}),
                    _rec(2, {"action": "place", "args": {"location": "home"}}, False, {"fault": "object.dropped", "dropped": "tube_acid", "grip_force_n": 5.0}),
                    _rec(3, {"action": "observe", "args": {}}, True, {}), _rec(4, grasp(70.0), True, {"grip_force_n": 70.0})]
    got = grip_that_held(traj)
    assert got == {"tube_acid": {"code": "grasp.slipped", "step": 1, "slipped_at_n": 5.0, "held_at_n": 70.0, "count": 2}}
    traj.actions = traj.actions[:3]
    assert grip_that_held(traj)["tube_acid"]["held_at_n"] is None  # nothing held it


def _run(*args: str) -> dict:
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run([sys.executable, "-m", "labconsole.cli", "run", "--variant", "wet_tube", "--headless", "--no-record", "--json", *args],
                         capture_output=True, text=True, env=env, timeout=300)
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "_log": out.stderr}


def test_wet_tube_inner_finds_the_slip_grips_harder_and_reaches_the_goal():
    result = _run("--method", "inner")
    assert result["success"], result["report"]
    assert "FAULT grasp.slipped: tube_acid" in result["_log"]


@pytest.mark.slow
def test_wet_tube_labevolver_grips_hard_first_on_its_second_visit(tmp_path):
    bank = str(tmp_path / "bank.duckdb")
    first = _run("--method", "labevolver", "--memory", bank)
    assert first["success"] and "FAULT grasp.slipped: tube_acid" in first["_log"]
    second = _run("--method", "labevolver", "--memory", bank)
    assert second["success"], second["report"]
    assert "FAULT" not in second["_log"]  # the remembered grip held from the first grasp
