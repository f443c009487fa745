"""Friction grasps: hold, creep, slip in a pour tilt, drops, and a trial's cost against the weld.

    labconsole bench grasp --json                 # every object, 20 seeds, and the trial ratio
    labconsole bench grasp --seeds 5 --no-trial   # a quick look at the holds only

Per object the lab handles (tubes, the probe, the rod, the beakers, the 250 mL sample beaker
filled to 240 mL: >= 300 g), on ``--seeds`` seeds (each seed its own lab noise and a grasp point
off by up to 2 mm, as the camera's estimate is):

- the object is taken through its skills with the force the planner chooses for it (a tube:
  grasp, dispense, pour, place; the probe: grasp, measure, rinse, place; the rod: grasp, stir,
  place; a beaker: grasp, carry, a 90 degree pour tilt, place), all through ``Lab.execute``;
- ``creep_um_s``: the object's drift in the hand while it hangs still for 5 s after the lift
  has settled for 1 s (the largest over the seeds), um/s;
- ``tilt_slip_mm``: how far the object's grasp point moved in the hand during a 90 degree tilt
  about the pinch axis at the pour's wrist speed and 2 s held there (the largest), mm;
- ``drops``: seeds on which the object fell, slipped or the grasp check failed at that force;
- ``low_force_drops``: the same with the force set to a tenth of the chosen one (the failure
  path: the lab must let it fall, and say so).

``trial_wall_ratio_vs_weld``: a ``bench trial``-style headless trial (``--task``, ``--seed``,
each in a fresh process started the way ``labconsole run --headless`` is) with friction grasps
over the same trial with the weld reference (``GripCfg.weld_reference()``: the lab as it was,
the only place the weld remains), ``--trial-repeats`` interleaved pairs, medians, in one run.
Benchmarks measure; they never assert.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

NAME = "grasp"
HELP = "friction grasps: per object and fill hold, creep (um/s), slip in a 90 deg pour tilt (mm), drops at the chosen and at a too-low force; trial wall time against the weld"

_MARK = "LABCONSOLE-BENCH-GRASP "
# The child times the command line itself, handed in from outside this module (a benchmark sits
# below the commands and never imports them), as ``bench trial`` does.
_CHILD = "import sys; from labconsole import cli; from labconsole.benchmarks.grasp import child_main; sys.exit(child_main(cli.main, sys.argv[1:]))"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, default=20, help="seeds per object (default 20)")
    parser.add_argument("--objects", default=None, help="comma-separated object ids (default: every kind the arm handles)")
    parser.add_argument("--no-trial", action="store_true", help="skip the trial wall-time ratio against the weld")
    parser.add_argument("--task", choices=["ph", "phec", "pour"], default="ph", help="task of the ratio's trial (default ph)")
    parser.add_argument("--seed", type=int, default=3, help="seed of the ratio's trial (default 3)")
    parser.add_argument("--trial-repeats", type=int, default=2, help="interleaved friction / weld trial pairs (default 2; medians)")
    parser.add_argument("--sweep", action="store_true", help="instead: the solver-settings sweep behind GripCfg's defaults (the filled 250 mL beaker, one seed per setting)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.seeds < 1 or args.trial_repeats < 1:
        raise SystemExit("labconsole bench grasp: --seeds and --trial-repeats must be at least 1")
    names = [c.object for c in CASES]
    wanted = names if args.objects is None else [o.strip() for o in args.objects.split(",") if o.strip()]
    unknown = [o for o in wanted if o not in names]
    if unknown:
        raise SystemExit(f"labconsole bench grasp: unknown object(s) {', '.join(unknown)}; valid: {', '.join(names)}")
    if args.sweep:
        return {"benchmark": NAME, "sweep": [sweep_row(name, grip, pads) for name, grip, pads in SWEEP]}
    out: dict[str, Any] = {"benchmark": NAME, "objects": [hold_row(c, args.seeds) for c in CASES if c.object in wanted]}
    if not args.no_trial:
        out.update(trial_ratio(args.task, args.seed, args.trial_repeats))
    return out


@dataclass(frozen=True)
class Case:
    """One object through its skills: the scenario it stands in, what it holds, the atomic
    actions after the grasp (the place ends every case)."""

    object: str
    scenario: str
    skills: tuple[dict[str, Any], ...]
    sample_ml: float | None = None  # the sample beaker's fill, mL
    tilted: bool = False  # a vessel: measure its slip in a 90 degree pour tilt
    second_beaker: bool = False  # the bench with a second 250 mL beaker holding the sample

    def lab_cfg(self) -> Any:
        from sim import LabCfg
        from sim import labware as lw
        from sim.scene import SceneCfg

        scene = SceneCfg(beakers=[lw.beaker_250ml("beaker", (0.0, 0.0)), lw.beaker_250ml("beaker_2", (-0.17, -0.06))]) if self.second_beaker else SceneCfg()
        return LabCfg(camera=False, scene=scene, sample_water_ml=self.sample_ml)


def _act(name: str, **args: Any) -> dict[str, Any]:
    return {"action": name, "args": args}


CASES: tuple[Case, ...] = (
    Case("tube_acid", "ph", (_act("dispense", reagent="HCl", mass_g=5.0), _act("pour", target="beaker", mass_g=5.0)), tilted=True),
    Case("probe", "ph", (_act("measure", target="beaker", quantities=["ph"]), _act("rinse"))),
    Case("rod", "ph", (_act("stir", target="beaker", duration_s=10.0),)),
    Case("beaker", "pour", (_act("move_to", target="source_beaker"),)),  # the empty 100 mL beaker
    Case("source_beaker", "pour", (_act("pour", target="beaker", mass_g=20.0, kp=0.02, kd=0.05),), tilted=True),
    # The filled 250 mL sample beaker (240 mL + 62 g of glass >= 300 g), poured into another.
    Case("beaker_2", "ph", (_act("pour", target="beaker", mass_g=20.0, kp=0.02, kd=0.05),), sample_ml=240.0, tilted=True, second_beaker=True),
)
#: The failure path: a grasp with this share of the force the gripper's datasheet says the load
#: needs (no margin) must let the object slip or fall, and say so.
LOW_FORCE_SHARE = 0.25
#: The grasp point's error, m: the camera's estimate of it is off by up to this much.
POINT_NOISE_M = 0.002
#: A pour's tilt in the slip measurement: its fastest wrist speed, rad/s, to 90 degrees, held.
TILT_RAD_S, TILT_RAD, TILT_HOLD_S = 1.2, math.pi / 2, 2.0
#: How long the object hangs still after the lift for the creep figure, s.
CREEP_S = 5.0
SETTLE_S = 1.0
GRASP_FAULTS = ("grasp.missed", "grasp.blocked", "grasp.one_finger", "grasp.slipped", "object.dropped")


def hold_row(case: Case, seeds: int) -> dict[str, Any]:
    """``case`` at the planner's force on ``seeds`` seeds, and at ``LOW_FORCE_SHARE`` of the
    force the load needs on as many; creep and tilt slip are the largest over the seeds."""
    print(f"[bench grasp] {case.object}: {seeds} seeds", file=sys.stderr, flush=True)
    runs = [_hold_once(case, seed, low=False) for seed in range(seeds)]
    low = [_hold_once(case, seed, low=True) for seed in range(seeds)]
    tilts = [r["tilt_slip_mm"] for r in runs if r["tilt_slip_mm"] is not None]
    return {
        "object": case.object, "vessel_g": runs[0]["vessel_g"], "fill_g": runs[0]["fill_g"], "seeds": seeds,
        "force_n": runs[0]["force_n"], "held": sum(r["held"] for r in runs),
        "creep_um_s": max(r["creep_um_s"] for r in runs), "tilt_slip_mm": max(tilts) if tilts else None,
        "drops": sum(not r["held"] for r in runs), "low_force_n": low[0]["force_n"], "low_force_drops": sum(not r["held"] for r in low),
        "faults": sorted({r["fault"] for r in runs + low if r["fault"]}),
    }


def _hold_once(case: Case, seed: int, low: bool) -> dict[str, Any]:
    import numpy as np

    from agents.skills.labskill import grip_force_needed_n, planned_grip_force_n
    from sim import Lab

    lab = Lab(case.lab_cfg(), seed=seed, scenario=case.scenario)
    item = next(i for i in lab.inventory() if i["id"] == case.object)
    vessel = lab.vessels.get(case.object)
    fill = 0.0 if vessel is None else vessel.liquid_g
    # The agent's belief: the sheet's tare and what the vessel holds (the dispense is planned).
    planned = fill + sum(float(a["args"]["mass_g"]) for a in case.skills if a["action"] == "dispense")
    gripper = lab.robot_limits()["gripper"]
    kind, height = str(item.get("kind")), item.get("height_m")
    force = LOW_FORCE_SHARE * grip_force_needed_n(item["mass_g"] + planned, kind, height, gripper) if low else planned_grip_force_n(item["mass_g"] + planned, kind, height, gripper)
    rng = np.random.default_rng(10_000 + seed)
    at = lab.site_pos(f"{case.object}_grasp") + rng.uniform(-POINT_NOISE_M, POINT_NOISE_M, 3)
    out = {"vessel_g": item["mass_g"], "fill_g": round(fill, 1), "force_n": round(force, 2), "held": False, "fault": None, "creep_um_s": None, "tilt_slip_mm": None}
    r = lab.execute(_act("grasp", object=case.object, at=at.round(4).tolist(), force_n=round(force, 2)))
    if r.ok:
        out["creep_um_s"] = round(_creep_um_s(lab, case.object), 3)
        if case.tilted and not low:
            out["tilt_slip_mm"] = round(_tilt_slip_mm(lab, case.object), 3)
        for act in (*case.skills, _act("place", location="home")):
            if lab.holding is None:
                break
            r = lab.execute(act)
            if not r.ok:
                break
    out["held"] = r.ok and lab.holding is None
    out["fault"] = r.fault
    return out


def _in_hand(lab: Any, obj: str) -> Any:
    """Where the object's grasp point is in the gripper's frame, m (what the hand camera sees)."""
    g = lab.model.body("panda/gripper").id
    rg = lab.data.xmat[g].reshape(3, 3)
    return (lab.site_pos(f"{obj}_grasp") - lab.data.xpos[g]) @ rg


def _creep_um_s(lab: Any, obj: str) -> float:
    """The object's drift in the hand while it hangs still for ``CREEP_S`` (stepped), um/s,
    after ``SETTLE_S`` for the lift's sway to die out (creep is the steady drift)."""
    import numpy as np

    lab.hold_arm()
    lab.advance(SETTLE_S)
    start = _in_hand(lab, obj)
    lab.advance(CREEP_S)
    return float(np.linalg.norm(_in_hand(lab, obj) - start)) * 1e6 / CREEP_S


def _tilt_slip_mm(lab: Any, obj: str) -> float:
    """The largest move of the object's grasp point in the hand while it is turned about the
    pinch axis to 90 degrees at the pour's wrist speed, held there, and turned back (mm): the
    pour's own tilt table, ticks and step, with nothing poured (the motion is the test)."""
    import numpy as np

    from sim.motion import SAFE_Z
    from sim.pour_controller import POUR_YAW, TiltTable

    here = lab.tcp_pos()
    lab.actions.motion.move_linear(np.array([here[0], here[1], SAFE_Z]), yaw=POUR_YAW)
    top = lab.body_pos(obj) + lab.body_axis(obj) * lab.vessels[obj].cfg.height_m / 2
    offset = (top - lab.tcp_pos()) + np.array([-lab.vessels[obj].cfg.radius_m, 0.0, 0.0])
    table = TiltTable.solve(lab, lab.tcp_pos() + offset, offset, lab.tcp_yaw())
    goal = min(TILT_RAD, table.reach_rad)
    start, worst, theta, hold = _in_hand(lab, obj), [0.0], [0.0], [0.0]

    def tick(dt: float) -> bool:
        if hold[0] < TILT_HOLD_S:
            theta[0] = min(goal, theta[0] + TILT_RAD_S * dt)
            hold[0] += dt if theta[0] >= goal else 0.0
        else:
            theta[0] = max(0.0, theta[0] - TILT_RAD_S * dt)
        lab.hold_arm(table.at(theta[0])[0])
        worst[0] = max(worst[0], float(np.linalg.norm(_in_hand(lab, obj) - start)))
        return not (hold[0] >= TILT_HOLD_S and theta[0] <= 0.0) and lab.hand.grip is not None and not lab.hand.dropped()

    lab.advance(2 * goal / TILT_RAD_S + TILT_HOLD_S + 1.0, on_tick=tick)
    lab.hand.rebase()  # the tilt is the test: the skills after it measure slip from here
    return worst[0] * 1000.0


def _sweep_settings() -> list[tuple[str, Any, Any]]:
    from sim.grasp import GripCfg

    default, stiff = (0.02, 1.0), (-250000.0, -8000.0)  # MuJoCo's default contact; the pads' (stiffness, damping)

    def _fixed(**settings: Any) -> GripCfg:
        """These settings for any load (no extra NoSlip for a heavy one)."""
        return GripCfg(heavy_noslip_iterations=settings.get("noslip_iterations", 0), **settings)

    return [
        ("implicitfast, pyramidal, impratio 1, default pads", _fixed(integrator="implicitfast", cone="pyramidal", impratio=1.0), default),
        ("implicitfast, elliptic, impratio 10, 8 ms pads", _fixed(integrator="implicitfast", impratio=10.0), (0.008, 1.0)),
        ("implicitfast, elliptic, impratio 10, 8 ms pads, noslip 10", _fixed(integrator="implicitfast", impratio=10.0, noslip_iterations=10), (0.008, 1.0)),
        ("discrete, elliptic, impratio 10, default pads", _fixed(impratio=10.0), default),
        ("discrete, elliptic, impratio 10, 8 ms pads", _fixed(impratio=10.0), (0.008, 1.0)),
        ("discrete, elliptic, impratio 10, stiff pads", _fixed(impratio=10.0), stiff),
        ("discrete, pyramidal, impratio 1, stiff pads", _fixed(cone="pyramidal", impratio=1.0), stiff),
        ("discrete, elliptic, impratio 30, stiff pads", _fixed(), stiff),
        ("discrete, elliptic, impratio 30, stiff pads, noslip 2 (chosen for beakers)", GripCfg(), stiff),
        ("discrete, elliptic, impratio 100, stiff pads", _fixed(impratio=100.0), stiff),
    ]


SWEEP = _sweep_settings()


def sweep_row(name: str, grip: Any, pads: tuple[float, float]) -> dict[str, Any]:
    """The filled 250 mL sample beaker with ``grip``'s settings and the pads' solref ``pads``:
    lifted, held still 5 s, tilted as a pour tilts it; its grasp point's moves in the hand (mm),
    the creep (um/s), and one held step's CPU time over an empty hand's in the same lab."""
    import time

    import mujoco
    import numpy as np

    from sim import Lab, LabCfg
    from sim import labware as lw
    from sim.motion import SAFE_Z
    from sim.scene import SceneCfg

    print(f"[bench grasp] sweep: {name}", file=sys.stderr, flush=True)
    scene = SceneCfg(beakers=[lw.beaker_250ml("beaker", (0.0, 0.0)), lw.beaker_250ml("beaker_2", (-0.17, -0.06))], grip=grip)
    lab = Lab(LabCfg(camera=False, scene=scene, sample_water_ml=240.0), seed=0)
    m, d = lab.model, lab.data
    for g in range(m.ngeom):
        if m.geom(g).name.endswith("_pad"):
            m.geom_solref[g] = pads

    def step_cpu_us() -> float:
        snap = mujoco.MjData(m)
        mujoco.mj_copyData(snap, m, d)
        t = time.thread_time()
        for _ in range(400):
            mujoco.mj_step(m, snap)
        return (time.thread_time() - t) / 400 * 1e6

    empty = step_cpu_us()
    row: dict[str, Any] = {"setting": name, "held": False, "lift_mm": None, "creep_um_s": None, "tilt_slip_mm": None, "step_cost_vs_empty": None, "fault": None}
    r = lab.execute(_act("grasp", object="beaker_2", at=lab.site_pos("beaker_2_grasp").round(4).tolist(), force_n=28.0))
    if not r.ok:
        row["fault"] = r.fault
        return row
    # The lift again from a little lower, measured: the grasp's own lift is already done.
    start, worst = _in_hand(lab, "beaker_2"), [0.0]
    watch = lab.hand.watch

    def measured() -> None:
        watch()
        worst[0] = max(worst[0], float(np.linalg.norm(_in_hand(lab, "beaker_2") - start)))

    lab.hand.watch = measured
    here = lab.tcp_pos()
    try:
        lab.actions.motion.move_linear(np.array([here[0], here[1], SAFE_Z - 0.1]))
        lab.actions.motion.move_linear(np.array([here[0], here[1], SAFE_Z]))
    except Exception as exc:  # the lab's ActionError: the hold failed in the lift
        row["fault"] = getattr(exc, "code", type(exc).__name__)
        return row
    finally:
        lab.hand.watch = watch
    row["lift_mm"] = round(worst[0] * 1000.0, 3)
    row["step_cost_vs_empty"] = round(step_cpu_us() / empty, 2)
    row["creep_um_s"] = round(_creep_um_s(lab, "beaker_2"), 3)
    row["tilt_slip_mm"] = round(_tilt_slip_mm(lab, "beaker_2"), 3)
    row["held"] = lab.holding == "beaker_2" and not lab.hand.dropped()
    return row


def trial_ratio(task: str, seed: int, repeats: int) -> dict[str, Any]:
    """The same headless trial with friction grasps and with the weld, interleaved, in fresh
    processes; the ratio of the medians of their trial wall (and CPU) times."""
    runs: dict[str, list[dict[str, Any]]] = {"friction": [], "weld": []}
    with tempfile.TemporaryDirectory(prefix="bench-grasp-") as tmp:
        for i in range(repeats):
            order = ("friction", "weld") if i % 2 == 0 else ("weld", "friction")
            for mode in order:
                # A fresh bank each time: both modes start every trial from the same memory.
                memory = str(Path(tmp) / f"{mode}-{i}.duckdb")
                print(f"[bench grasp] trial {task} seed {seed}, {mode} ({i + 1}/{repeats})", file=sys.stderr, flush=True)
                runs[mode].append(_trial(mode, task, seed, memory))
    med = {mode: {k: statistics.median(r[k] for r in rows) for k in ("trial_wall_s", "trial_cpu_s", "lab_time_s")} for mode, rows in runs.items()}
    return {
        "trial": {"task": task, "seed": seed, "repeats": repeats,
                  "friction": {**{k: round(v, 3) for k, v in med["friction"].items()}, "successes": sum(bool(r["success"]) for r in runs["friction"]), "stepped_sim_s": runs["friction"][0]["stepped_sim_s"]},
                  "weld": {**{k: round(v, 3) for k, v in med["weld"].items()}, "successes": sum(bool(r["success"]) for r in runs["weld"]), "stepped_sim_s": runs["weld"][0]["stepped_sim_s"]}},
        "trial_wall_ratio_vs_weld": round(med["friction"]["trial_wall_s"] / med["weld"]["trial_wall_s"], 3),
        "trial_cpu_ratio_vs_weld": round(med["friction"]["trial_cpu_s"] / med["weld"]["trial_cpu_s"], 3),
    }


def _trial(mode: str, task: str, seed: int, memory: str) -> dict[str, Any]:
    argv = [mode, "run", "--headless", "--json", "--task", task, "--seed", str(seed), "--memory", memory]
    out = subprocess.run([sys.executable, "-c", _CHILD, *argv], capture_output=True, text=True, env=dict(os.environ))
    figures = next((json.loads(line[len(_MARK):]) for line in out.stdout.splitlines() if line.startswith(_MARK)), None)
    if figures is None:
        tail = (out.stderr or out.stdout).strip().splitlines()[-5:]
        raise SystemExit(f"labconsole bench grasp: the {mode} trial process failed: " + " | ".join(tail))
    return figures


def child_main(command: Any, argv: list[str]) -> int:
    """``MODE run ...`` in this process: ``command`` (``labconsole.cli.main``: ``labconsole run``)
    with the lab's grasps as ``MODE``
    (``friction`` or ``weld``), the trial timed in wall and CPU time; one marked line of figures.

    Only the trial is timed, not each physics call: ``bench trial``'s per-call instrumentation
    costs the same per ``mj_step`` call whatever the step does, and friction grasps make more,
    cheaper calls than the weld's kinematic playback (the ratio would measure the harness).
    """
    import dataclasses

    import sim.lab as lab_module
    from labconsole.benchmarks.trial import _CapturedStdout, _count_motion, time_the_trial
    from sim.grasp import GripCfg

    mode, argv = argv[0], argv[1:]
    if mode == "weld":
        scene_for = lab_module.scene_for
        lab_module.scene_for = lambda cfg, scenario: dataclasses.replace(scene_for(cfg, scenario), grip=GripCfg.weld_reference())
    timing: dict[str, float] = {}
    time_the_trial(timing)
    stepped = _count_motion()
    captured = _CapturedStdout()
    with captured:
        rc = command(argv)
    if rc not in (0, 3) or "trial_wall_s" not in timing:
        sys.stderr.write(captured.text)
        return rc or 1
    result = json.loads(captured.text.strip().splitlines()[-1])
    print(_MARK + json.dumps({"mode": mode, "success": result.get("success"), "lab_time_s": result.get("lab_time_s"), "stepped_sim_s": round(stepped["physics_s"], 2),
                              "trial_wall_s": round(timing["trial_wall_s"], 4), "trial_cpu_s": round(timing["trial_cpu_s"], 4)}))
    return 0
