"""Speed of the simulated lab: real-time factors, per-step overhead over bare MuJoCo, RGB-D cost.

- ``realtime_factor``: lab seconds per wall second of a headless pH trial (no camera) made of
  real atomic actions: three rounds of fetch tube, dispense, pour, return tube, stir, measure,
  rinse.
- ``pour_realtime_factor``: the same for the ``pour`` scenario (grasp the source, pour 20 g).
- ``raw_mujoco_ratio``: wall time of the lab stepping its physics for a motion (trajectory
  set-points, collision check, instruments each 20 ms tick) over bare ``mj_step`` on the same
  model for the same simulated time: what our Python costs per step.
- ``rgbd_ms``: one 640x480 RGB + depth frame (median), on whatever GL the machine has.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim import Lab

NAME = "sim"
HELP = "simulated lab: realtime_factor (pH trial), pour_realtime_factor, raw_mujoco_ratio, rgbd_ms"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="trial seed (default 0)")
    parser.add_argument("--rounds", type=int, default=3, help="addition rounds in the pH trial (default 3)")
    parser.add_argument("--frames", type=int, default=20, help="RGB-D frames to time (default 20)")
    parser.add_argument("--no-camera", action="store_true", help="skip the RGB-D timing (no GL on this machine)")


def _grasp(lab: Lab, obj: str) -> dict[str, Any]:
    return {"action": "grasp", "args": {"object": obj, "at": lab.data.site(f"{obj}_grasp").xpos.tolist()}}


def ph_trial(lab: Lab, rounds: int) -> list[Any]:
    """A scripted pH procedure of real atomic actions; returns the results."""
    results = []

    def do(act: dict[str, Any]) -> None:
        r = lab.execute(act)
        results.append(r)
        if not r.ok:
            raise RuntimeError(f"{act['action']} failed in the benchmark trial: {r.fault}: {r.message}")

    for i in range(rounds):
        tube, reagent = ("tube_acid", "HCl") if i % 2 == 0 else ("tube_base", "NaOH")
        do(_grasp(lab, tube))
        do({"action": "dispense", "args": {"reagent": reagent, "mass_g": 1.0}})
        do({"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}})
        do({"action": "place", "args": {"location": "home"}})
        do(_grasp(lab, "rod"))
        do({"action": "stir", "args": {"target": "beaker", "duration_s": 20.0}})
        do({"action": "place", "args": {"location": "home"}})
        do(_grasp(lab, "probe"))
        do({"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}})
        do({"action": "rinse", "args": {}})
        do({"action": "place", "args": {"location": "home"}})
    return results


def run(args: argparse.Namespace) -> dict[str, Any]:
    import mujoco
    import numpy as np

    from sim import Lab, LabCfg
    from sim.robot import tool_rotation

    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    lab = Lab(LabCfg(camera=False), seed=args.seed)
    out["lab_build_s"] = round(time.perf_counter() - t0, 3)

    lab.reset(seed=args.seed)
    t0 = time.perf_counter()
    results = ph_trial(lab, args.rounds)
    wall = time.perf_counter() - t0
    out["ph_trial_actions"] = len(results)
    out["ph_trial_lab_s"] = round(lab.clock(), 1)
    out["ph_trial_wall_s"] = round(wall, 3)
    out["realtime_factor"] = round(lab.clock() / wall, 1)

    lab.reset(seed=args.seed, scenario="pour:water")
    t0 = time.perf_counter()
    for act in (_grasp(lab, "source_beaker"), {"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 0.02, "kd": 0.05}}):
        r = lab.execute(act)
        if not r.ok:
            raise RuntimeError(f"{act['action']} failed in the pour benchmark: {r.fault}: {r.message}")
    wall = time.perf_counter() - t0
    out["pour_lab_s"] = round(lab.clock(), 1)
    out["pour_wall_s"] = round(wall, 3)
    out["pour_realtime_factor"] = round(lab.clock() / wall, 1)

    # Stepping cost: a 2 s joint-space motion through the lab vs bare mj_step, same model.
    lab.reset(seed=args.seed)
    q0 = lab.arm_q()
    goal = np.array([0.1, 0.05, 0.30])
    traj = lab.kin.line(q0, goal, tool_rotation(0.0, lab.kin.natural_yaw(goal)), min_duration_s=2.0)
    state = mujoco.MjData(lab.model)
    mujoco.mj_copyData(state, lab.model, lab.data)
    lab_times, raw_times = [], []
    for _ in range(5):  # interleaved, best of 5 each: the machine may be shared
        mujoco.mj_copyData(lab.data, lab.model, state)
        t0 = time.perf_counter()
        # on_tick keeps the motion on the physics (a quiet bench would play it back kinematically).
        lab.actions.motion.follow(traj, on_tick=lambda dt: None)
        lab_times.append(time.perf_counter() - t0)
        steps = round((traj.duration_s + 0.25) / lab.model.opt.timestep)
        mujoco.mj_copyData(lab.data, lab.model, state)
        t0 = time.perf_counter()
        mujoco.mj_step(lab.model, lab.data, nstep=steps)
        raw_times.append(time.perf_counter() - t0)
    out["mj_step_us"] = round(min(raw_times) / steps * 1e6, 1)
    out["raw_mujoco_ratio"] = round(min(lab_times) / min(raw_times), 2)

    if not args.no_camera:
        cam = Lab(LabCfg(camera=True), seed=args.seed)
        cam.capture_rgbd()  # context and buffers
        times = []
        for _ in range(args.frames):
            t0 = time.perf_counter()
            cam.capture_rgbd()
            times.append(time.perf_counter() - t0)
        out["rgbd_ms"] = round(statistics.median(times) * 1000, 1)
        out["rgbd_p90_ms"] = round(sorted(times)[int(0.9 * (len(times) - 1))] * 1000, 1)
        out["gl_renderer"] = _gl_renderer(cam)
        cam.close()
    return out


def _gl_renderer(lab: Lab) -> str:
    """Which OpenGL implementation rendered the frames (software or a GPU)."""
    try:
        from OpenGL import GL

        lab._renderer._gl_context.make_current()
        return (GL.glGetString(GL.GL_RENDERER) or b"").decode()
    except Exception:  # PyOpenGL missing or no current context: the figure stands without it
        return "unknown"
