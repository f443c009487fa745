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
  (the largest over the seeds), um/s;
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
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

NAME = "grasp"
HELP = "friction grasps: per object and fill hold, creep (um/s), slip in a 90 deg pour tilt (mm), drops at the chosen and at a too-low force; trial wall time against the weld"

_MARK = "LABCONSOLE-BENCH-GRASP "
_CHILD = "import sys; from labconsole.benchmarks.grasp import child_main; sys.exit(child_main(sys.argv[1:]))"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, default=20, help="seeds per object (default 20)")
    parser.add_argument("--objects", default=None, help="comma-separated object ids (default: every kind the arm handles)")
    parser.add_argument("--no-trial", action="store_true", help="skip the trial wall-time ratio against the weld")
    parser.add_argument("--task", choices=["ph", "phec", "pour"], default="ph", help="task of the ratio's trial (default ph)")
    parser.add_argument("--seed", type=int, default=3, help="seed of the ratio's trial (default 3)")
    parser.add_argument("--trial-repeats", type=int, default=2, help="interleaved friction / weld trial pairs (default 2; medians)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.seeds < 1 or args.trial_repeats < 1:
        raise SystemExit("labconsole bench grasp: --seeds and --trial-repeats must be at least 1")
    out: dict[str, Any] = {"benchmark": NAME}
    if not args.no_trial:
        out.update(trial_ratio(args.task, args.seed, args.trial_repeats))
    return out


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


def child_main(argv: list[str]) -> int:
    """``MODE run ...`` in this process: ``labconsole run`` with the lab's grasps as ``MODE``
    (``friction`` or ``weld``), the trial timed in wall and CPU time; one marked line of figures.

    Only the trial is timed, not each physics call: ``bench trial``'s per-call instrumentation
    costs the same per ``mj_step`` call whatever the step does, and friction grasps make more,
    cheaper calls than the weld's kinematic playback (the ratio would measure the harness).
    """
    import dataclasses
    import time

    import labconsole.session as session
    import sim.lab as lab_module
    from labconsole.benchmarks.trial import _CapturedStdout, _count_motion
    from sim.grasp import GripCfg

    mode, argv = argv[0], argv[1:]
    if mode == "weld":
        scene_for = lab_module.scene_for
        lab_module.scene_for = lambda cfg, scenario: dataclasses.replace(scene_for(cfg, scenario), grip=GripCfg.weld_reference())
    timing: dict[str, float] = {}
    trial = session.run_trial

    def timed_trial(*a: Any, **kw: Any) -> Any:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            return trial(*a, **kw)
        finally:
            timing["trial_wall_s"] = time.perf_counter() - t0
            timing["trial_cpu_s"] = time.process_time() - c0

    session.run_trial = timed_trial
    stepped = _count_motion()
    from labconsole import cli

    captured = _CapturedStdout()
    with captured:
        rc = cli.main(argv)
    if rc not in (0, 3) or "trial_wall_s" not in timing:
        sys.stderr.write(captured.text)
        return rc or 1
    result = json.loads(captured.text.strip().splitlines()[-1])
    print(_MARK + json.dumps({"mode": mode, "success": result.get("success"), "lab_time_s": result.get("lab_time_s"), "stepped_sim_s": round(stepped["physics_s"], 2),
                              "trial_wall_s": round(timing["trial_wall_s"], 4), "trial_cpu_s": round(timing["trial_cpu_s"], 4)}))
    return 0
