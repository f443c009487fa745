"""``labconsole bench trial``: the command runs a real headless trial in its own process and
prints the breakdown (a test of the command and its report, not of its figures)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from labconsole.benchmarks import trial as bench_trial

QUICK = ["--max-steps", "3", "--seed", "3"]


def _bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "labconsole.cli", "bench", "trial", *args], capture_output=True, text=True, timeout=280)


@pytest.fixture(scope="module")
def figures() -> dict:
    out = _bench("--json", *QUICK)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_json_has_the_breakdown_the_realtime_factor_and_the_limit(figures: dict) -> None:
    assert figures["benchmark"] == "trial" and figures["trials"] == 1 and figures["seeds"] == [3]
    breakdown = figures["breakdown_s"]
    assert set(breakdown) == set(bench_trial.CATEGORIES) == set(figures["breakdown_cpu_s"])
    assert all(v >= 0.0 for v in breakdown.values())
    # Exclusive times: together they are the trial's wall time (other is the remainder).
    assert sum(breakdown.values()) == pytest.approx(figures["trial_wall_s"], rel=0.02, abs=0.01)
    assert breakdown["physics"] > 0 and breakdown["observer"] > 0
    assert figures["lab_time_s"] > 0 and figures["realtime_factor"] == pytest.approx(figures["lab_time_s"] / figures["trial_wall_s"], rel=0.01)
    assert figures["startup_to_first_step_s"] > 0
    physics = figures["physics"]
    assert physics["mj_step_calls"] > 0 and physics["raw_replay_wall_s"] > 0
    # The ratio compares mj_step with its replay: the kinematic poses' share of physics is not in it.
    assert 0.0 <= physics["kinematic_pose_wall_s"] < breakdown["physics"]
    assert physics["raw_mj_step_ratio"] == pytest.approx((breakdown["physics"] - physics["kinematic_pose_wall_s"]) / physics["raw_replay_wall_s"], rel=0.02, abs=0.01)
    assert figures["observer_refresh_ms"]["count"] >= 1 and figures["observer_refresh_ms"]["median_cpu"] > 0
    # CPU time can exceed wall time (rendering and BLAS threads), so only its presence is pinned.
    assert figures["realtime_factor_cpu"] > 0
    # A headless trial loads no TUI and no Rerun.
    assert "textual" not in figures["heavy_modules_loaded"] and "rerun" not in figures["heavy_modules_loaded"]


def test_table_names_every_figure(figures: dict) -> None:
    from labconsole.commands.bench import format_table  # what `labconsole bench trial` prints without --json

    table = format_table(figures)
    for word in ("realtime_factor", "startup_to_first_step_s", "breakdown_s", "physics", "observer", "limit_realtime_factor"):
        assert word in table


def test_bad_counts_are_refused_without_a_traceback() -> None:
    out = _bench("--trials", "0")
    assert out.returncode != 0
    assert "--trials must be at least 1" in out.stderr and "Traceback" not in out.stderr


def test_the_replay_steps_the_trials_own_physics() -> None:
    # The denominator of overhead_vs_raw_physics: the trial's mj_step calls on bare MuJoCo, from
    # where the trial stood. Replayed from the first state only, the arm never went where the
    # kinematic poses put it: with a friction grasp it held nothing (the gripper 0.15 m from the
    # tube, median) and stepped a cheaper bench.
    import mujoco
    import numpy as np

    patched = ("mj_step", "mj_forward", "mj_kinematics", "mj_collision")
    originals = {name: getattr(mujoco, name) for name in patched}
    physics = bench_trial._Physics(bench_trial._Clock())  # wraps them module-wide: put back below
    try:
        from sim import Lab, LabCfg

        lab = Lab(LabCfg(camera=False), seed=0)
        grasp = lab.execute({"action": "grasp", "args": {"object": "tube_acid", "at": lab.site_pos("tube_acid_grasp").round(4).tolist()}})
        assert grasp.ok and lab.holding == "tube_acid"
        options = (lab.model.opt.timestep, lab.model.opt.noslip_iterations, lab.model.tree_sleep_policy.copy())
        wall, reseated = physics.replay()
        assert wall > 0 and reseated is not None
        # It runs on from each call's end and is put back only where the lab moved the bench.
        assert 0.0 < reseated < 0.9
        assert (lab.model.opt.timestep, lab.model.opt.noslip_iterations) == options[:2]
        assert np.array_equal(lab.model.tree_sleep_policy, options[2])
    finally:
        for name, fn in originals.items():
            setattr(mujoco, name, fn)
