"""Every scene we ship steps cleanly (menagerie model_test style) and the arm's envelope holds."""

import mujoco
import numpy as np
import pytest

from sim import labware as lw
from sim import scene as sc
from sim.lab import scene_for
from sim.robot import ArmCfg, ArmKinematics

PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47)


def halton(index: int, base: int) -> float:
    """The ``index``-th element of the van der Corput sequence in ``base`` (deterministic)."""
    f, r = 1.0, 0.0
    while index > 0:
        f /= base
        r += f * (index % base)
        index //= base
    return r


SCENES = {
    "bench": sc.SceneCfg(),
    "pour": scene_for(sc.SceneCfg(), "pour"),
    "full_shelf": sc.SceneCfg(stations=[*sc.default_stations(), *sc.extra_stations()]),
}


@pytest.mark.parametrize("name", SCENES)
def test_scene_steps_one_second_under_halton_control_noise_without_warnings(name):
    model, _ = sc.compile_scene(SCENES[name])
    data = mujoco.MjData(model)
    arm = ArmCfg()
    for i in range(1, 8):
        data.qpos[model.joint(f"panda/joint{i}").qposadr[0]] = arm.home_q[i - 1]
    mujoco.mj_forward(model, data)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    centre = np.clip(data.qpos[[model.actuator(a).trnid[0] for a in range(model.nu)]], lo, hi)
    for step in range(int(1.0 / model.opt.timestep)):
        noise = np.array([halton(step + 1, PRIMES[a]) for a in range(model.nu)]) - 0.5
        data.ctrl[:] = np.clip(centre + 0.1 * (hi - lo) * noise, lo, hi)
        mujoco.mj_step(model, data)
    warnings = {mujoco.mjtWarning(i).name: data.warning[i].number for i in range(len(data.warning)) if data.warning[i].number}
    assert warnings == {}
    assert np.all(np.isfinite(data.qpos))


def test_points_inside_the_published_envelope_are_reachable():
    from sim import Lab, LabCfg

    env = Lab(LabCfg(camera=False)).robot_limits()["reach_envelope"]
    kin = ArmKinematics(ArmCfg())
    shoulder = np.array(env["shoulder"])
    rng = np.random.default_rng(7)
    inside, failed = 0, []
    while inside < 150:
        p = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.35, 0.45), rng.uniform(0.03, 0.45)])
        wrist = p + np.array([0.0, 0.0, env["wrist_offset_m"]])
        if np.linalg.norm(wrist - shoulder) <= env["r_max"] and np.linalg.norm((p - shoulder)[:2]) >= env["r_min_horizontal"]:
            inside += 1
            if not kin.reachable(p):
                failed.append(p.round(3).tolist())
    assert len(failed) <= 2, failed


def test_every_labware_item_lies_in_the_reach_box():
    from sim import Lab, LabCfg

    limits = Lab(LabCfg(camera=False)).robot_limits()
    lo, hi = np.array(limits["reach_min"]), np.array(limits["reach_max"])
    cfg = sc.SceneCfg(stations=[*sc.default_stations(), *sc.extra_stations()])
    for v in cfg.vessels:
        p = np.array([*v.pos, v.height_m])
        assert np.all(p >= lo) and np.all(p <= hi), v.name


def test_points_beyond_the_envelope_are_reported_unreachable():
    kin = ArmKinematics(ArmCfg())
    assert not kin.reachable(np.array([0.0, -0.45, 0.05]))  # 1 m from the shoulder
    assert not kin.reachable(np.array([0.0, 0.56, 0.10]))  # inside the base


def test_every_labware_item_stands_within_reach():
    cfg = sc.SceneCfg(stations=[*sc.default_stations(), *sc.extra_stations()])
    kin = ArmKinematics(cfg.arm)
    for v in cfg.vessels:
        assert kin.reachable(np.array([*v.pos, v.height_m - 0.01])), v.name
    for t in cfg.tools:
        assert kin.reachable(np.array([*t.pos, t.height_m - 0.01])), t.name


def test_labware_capacities_fit_their_geometry():
    for v in (lw.beaker_100ml(), lw.beaker_250ml(), lw.test_tube_15ml("t", (0, 0), (1, 1, 1, 1))):
        assert v.capacity_ml < v.brim_ml < 1.5 * v.capacity_ml
