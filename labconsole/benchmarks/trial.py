"""Where a headless trial's wall time goes, its real-time factor, and the physics-only limit.

    labconsole bench trial --json                      # one headless pH trial, seed 3
    labconsole bench trial --task phec --seed 1 --trials 3 --memory runs/b.duckdb --record runs/rec

Each trial runs in a fresh process exactly as ``labconsole run --headless`` runs it (the same
command-line entry point), so the start-up figure is what a person waits for: from starting the
process to its first physics step. Inside that process the functions that do each kind of work
are timed (exclusive time: a chemistry call made by the policy counts as chemistry, not as
policy):

- ``physics``: ``mujoco.mj_step`` / ``mj_forward``, and the ``mj_kinematics`` / ``mj_collision``
  of motions played back kinematically on the bench's model (``kinematic_poses``);
- ``rendering``: RGB-D frames (``sim.camera``);
- ``observer``: the agent's Observer (detection from frames, updates from feedback);
- ``chemistry``: PHREEQC, the lab's truth (``sim.chemistry``) and the agent's model;
- ``robot_ik``: IK and joint trajectories (``sim.robot``);
- ``lab_control``: the rest of the lab's actions (instrument ticks, the pour controller's
  outflow model, contact checks): ``Lab.execute`` less what is above;
- ``gate_and_policy``: the safety gate and the policy's proposals;
- ``bank``: the experience bank (retrieval, step log, maintenance) and the Strategist;
- ``recording``: MCAP writing and camera-event encoding (JPEG);
- ``other``: the trial loop itself (events, state copies, Supervisor).

Each category is also given in CPU time of the trial's thread (``breakdown_cpu_s``,
``realtime_factor_cpu``): on a machine shared with others, wall time includes waiting for a
core and CPU time does not.

The limit is measured in the same run: every ``mj_step`` call of the trial is replayed on bare
MuJoCo from the state that call started from (recorded with it, with the model options and sleep
the lab set), each call timed alone, so ``raw_mj_step_ratio`` (the trial's ``mj_step`` wall time
over the replay's) and ``limit_realtime_factor`` (lab time over the replay's wall time) make
figures from a shared or a different machine comparable, and ``overhead_vs_raw_physics`` divides
by the trial's own physics. (Until 2026-12 the controls were replayed from the first call's state
only: with friction grasps that replay's arm, never posed where the trial's was, held nothing and
stepped a cheaper bench; it is still printed as ``raw_replay_from_first_state_wall_s``.)
Benchmarks measure; they never assert.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

NAME = "trial"
HELP = "headless trials: wall-time breakdown (physics, rendering, Observer, chemistry, gate and policy, bank, recording, start-up), real-time factor, raw mj_step limit"
CATEGORIES = ("physics", "rendering", "observer", "chemistry", "robot_ik", "lab_control", "gate_and_policy", "bank", "recording", "other")
TARGETS = {"realtime_factor": 150.0, "observer_refresh_ms": 30.0, "startup_to_first_step_s": 0.5}
_MARK = "LABCONSOLE-BENCH-TRIAL "


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", choices=["ph", "phec", "pour"], default="ph", help="trial task (default ph)")
    parser.add_argument("--seed", type=int, default=3, help="seed of the first trial (default 3; trial i uses seed + i)")
    parser.add_argument("--trials", type=int, default=1, help="how many trials, each in a fresh process (default 1)")
    parser.add_argument("--method", default="labevolver", help="method (default labevolver)")
    parser.add_argument("--memory", metavar="PATH", default=None, help="experience bank the trials share (default: a fresh one in a temporary folder)")
    parser.add_argument("--record", metavar="DIR", default=None, help="also record each trial to MCAP in DIR (default: no recording, as labconsole run --headless)")
    parser.add_argument("--max-steps", type=int, default=120, help="Operator steps per trial (default 120; fewer for a quick look)")
    parser.add_argument("--profile", metavar="FILE", default=None, help="also write cProfile statistics of the (last) trial process to FILE (slows it down)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.trials < 1:
        raise SystemExit("labconsole bench trial: --trials must be at least 1")
    if args.max_steps < 1:
        raise SystemExit("labconsole bench trial: --max-steps must be at least 1")
    with tempfile.TemporaryDirectory(prefix="bench-trial-") as tmp:
        memory = args.memory or str(Path(tmp) / "bank.duckdb")
        trials = [_run_child(args, args.seed + i, memory, last=i == args.trials - 1) for i in range(args.trials)]
    return summarise(trials, args)


def _run_child(args: argparse.Namespace, seed: int, memory: str, last: bool) -> dict[str, Any]:
    argv = ["run", "--headless", "--json", "--task", args.task, "--seed", str(seed), "--method", args.method,
            "--memory", memory, "--max-steps", str(args.max_steps)]
    if args.record:
        argv += ["--record", str(Path(args.record))]
    env = dict(os.environ)
    if args.profile and last:
        env["LABCONSOLE_BENCH_PROFILE"] = str(Path(args.profile).resolve())
    # The child times the command line itself (``labconsole.cli.main``), handed in from outside
    # this module: a benchmark sits below the commands and never imports them.
    code = "import sys; from labconsole import cli; from labconsole.benchmarks.trial import child_main; sys.exit(child_main(cli.main, sys.argv[1:]))"
    spawned = time.time()
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env)
    figures = next((json.loads(line[len(_MARK):]) for line in out.stdout.splitlines() if line.startswith(_MARK)), None)
    if figures is None:
        tail = (out.stderr or out.stdout).strip().splitlines()[-5:]
        raise SystemExit(f"labconsole bench trial: the trial process (seed {seed}) failed: " + " | ".join(tail))
    figures["startup_to_first_step_s"] = round(figures.pop("first_step_unix") - spawned, 3) if figures.get("first_step_unix") else None
    return figures


def summarise(trials: list[dict[str, Any]], args: argparse.Namespace) -> dict[str, Any]:
    """The benchmark's figures: totals over the trials, the breakdown and each trial's row."""
    lab_s = sum(t["lab_time_s"] for t in trials)
    wall_s = sum(t["trial_wall_s"] for t in trials)
    cpu_s = sum(t["trial_cpu_s"] for t in trials)
    breakdown = {c: round(sum(t["breakdown_s"][c] for t in trials), 3) for c in CATEGORIES}
    breakdown_cpu = {c: round(sum(t["breakdown_cpu_s"][c] for t in trials), 3) for c in CATEGORIES}
    refresh_cpu = [ms for t in trials for ms in t["observer_refresh_cpu_ms"]]
    startups = [t["startup_to_first_step_s"] for t in trials if t["startup_to_first_step_s"] is not None]
    refreshes = [ms for t in trials for ms in t["observer_refresh_ms"]]
    raw = sum(t["raw_replay_wall_s"] for t in trials)
    raw_first = sum(t.get("raw_replay_from_first_state_wall_s", 0.0) for t in trials)
    physics = breakdown["physics"]
    pose_wall = sum(t.get("kinematic_pose_wall_s", 0.0) for t in trials)
    end_to_end = wall_s + sum(startups)
    parts = {**breakdown, "startup": sum(startups)}
    return {
        "benchmark": NAME,
        "command": "labconsole bench trial " + " ".join(sys.argv[3:]) if sys.argv[1:3] == ["bench", "trial"] else None,
        "task": args.task, "trials": len(trials), "seeds": [t["seed"] for t in trials],
        "successes": sum(bool(t["success"]) for t in trials),
        "lab_time_s": round(lab_s, 2),
        "trial_wall_s": round(wall_s, 3),
        "realtime_factor": round(lab_s / wall_s, 1) if wall_s else None,
        "realtime_factor_with_startup": round(lab_s / (wall_s + sum(startups)), 1) if wall_s else None,
        # On a shared machine wall time includes waiting for a core; CPU time does not.
        "trial_cpu_s": round(cpu_s, 3),
        "realtime_factor_cpu": round(lab_s / cpu_s, 1) if cpu_s else None,
        "startup_to_first_step_s": round(max(startups), 3) if startups else None,
        "startup_cpu_s": round(max(t["startup_cpu_s"] or 0.0 for t in trials), 3),
        # With PYTHONDONTWRITEBYTECODE set no .pyc is ever written, and every trial process
        # compiles the project's modules from source again: ~0.2 s of its start-up (measured).
        "bytecode_cache": not sys.flags.dont_write_bytecode,
        # The ratio: everything a person waits for (start-up included) over bare MuJoCo
        # stepping the same trial's physics, measured in this run; then each part in units of
        # that raw physics (they add up to the ratio) and as a share of the end-to-end wall.
        "end_to_end_wall_s": round(end_to_end, 3),
        "overhead_vs_raw_physics": round(end_to_end / raw, 2) if raw else None,
        "overhead_parts_vs_raw": {c: round(v / raw, 2) for c, v in parts.items()} if raw else None,
        "overhead_share": {c: round(v / end_to_end, 3) for c, v in parts.items()} if end_to_end else None,
        "breakdown_s": breakdown,
        "breakdown_share": {c: round(v / wall_s, 3) if wall_s else None for c, v in breakdown.items()},
        "breakdown_cpu_s": breakdown_cpu,
        "observer_refresh_ms": {"count": len(refreshes), "median": _median(refreshes), "max": round(max(refreshes), 1) if refreshes else None,
                                "median_cpu": _median(refresh_cpu)},
        "physics": {
            "mj_step_calls": sum(t["mj_step_calls"] for t in trials),
            # Control ticks of motions played back kinematically (a pose and a contact check each).
            "kinematic_poses": sum(t.get("kinematic_poses", 0) for t in trials),
            "kinematic_pose_wall_s": round(pose_wall, 3),
            "stepped_sim_s": round(sum(t["stepped_sim_s"] for t in trials), 2),
            "motion_lab_s": round(sum(t["motion_lab_s"] for t in trials), 2),
            "raw_replay_wall_s": round(raw, 3),
            # The share of calls before which the replay was put back where the trial stood (after
            # a kinematic pose, a put-down); the highest over the trials.
            "raw_replay_reseated_share": max((t["raw_replay_reseated_share"] for t in trials if t.get("raw_replay_reseated_share") is not None), default=None),
            # The baseline before each call's state was recorded: the controls replayed from the
            # first state only (its arm never goes where the kinematic poses put it, so with
            # friction grasps it holds nothing); for comparison with earlier figures.
            "raw_replay_from_first_state_wall_s": round(raw_first, 3),
            "overhead_vs_raw_from_first_state": round(end_to_end / raw_first, 2) if raw_first else None,
            # mj_step's share of the physics over the same calls on bare MuJoCo.
            "raw_mj_step_ratio": round((physics - pose_wall) / raw, 2) if raw else None,
            "limit_realtime_factor": round(lab_s / raw, 1) if raw else None,
        },
        "heavy_modules_loaded": sorted({m for t in trials for m in t["heavy_modules_loaded"]}),
        "targets": TARGETS,
        "per_trial": [{"seed": t["seed"], "success": t["success"], "lab_s": t["lab_time_s"], "wall_s": t["trial_wall_s"],
                       "rtf": round(t["lab_time_s"] / t["trial_wall_s"], 1) if t["trial_wall_s"] else None,
                       "startup_s": t["startup_to_first_step_s"]} for t in trials],
    }


def _median(values: list[float]) -> float | None:
    if not values:
        return None
    s = sorted(values)
    return round(s[len(s) // 2] if len(s) % 2 else (s[len(s) // 2 - 1] + s[len(s) // 2]) / 2, 1)


# --------------------------------------------------------------------------- the trial process


class _Clock:
    """Exclusive wall time per category: nested timed calls are charged to the innermost one."""

    def __init__(self) -> None:
        self.total = {c: 0.0 for c in CATEGORIES}
        self.cpu = {c: 0.0 for c in CATEGORIES}  # the same in this thread's CPU time
        self._stack: list[list[float]] = []  # [start, children's time, cpu start, children's cpu]

    def wrap(self, category: str, fn: Callable[..., Any], on_done: Callable[[float, float], None] | None = None) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*a: Any, **kw: Any) -> Any:
            frame = [time.perf_counter(), 0.0, time.thread_time(), 0.0]
            self._stack.append(frame)
            try:
                return fn(*a, **kw)
            finally:
                self._stack.pop()
                spent = time.perf_counter() - frame[0]
                spent_cpu = time.thread_time() - frame[2]
                self.total[category] += spent - frame[1]
                self.cpu[category] += spent_cpu - frame[3]
                if self._stack:
                    self._stack[-1][1] += spent
                    self._stack[-1][3] += spent_cpu
                if on_done is not None:
                    on_done(spent, spent_cpu)

        timed.__wrapped_for_bench__ = True  # type: ignore[attr-defined]
        return timed

    def patch(self, owner: Any, name: str, category: str, on_done: Callable[[float, float], None] | None = None) -> None:
        fn = getattr(owner, name, None)
        if fn is not None and not getattr(fn, "__wrapped_for_bench__", False):
            setattr(owner, name, self.wrap(category, fn, on_done))


class _Physics:
    """Counts and records every mj_step call with the state it started from, so the same steps
    can be replayed on bare MuJoCo."""

    _CHUNK = 4096  # recorded calls per array

    def __init__(self, clock: _Clock) -> None:
        import mujoco
        import numpy as np

        self.mujoco, self.np, self.clock = mujoco, np, clock
        # What a call's start is: the integration state (positions, velocities, warm start,
        # controls, applied joint forces, active equalities, time, mocap) but the applied body
        # forces, which the lab never sets (150 of 371 numbers).
        self.spec = int(mujoco.mjtState.mjSTATE_INTEGRATION) & ~int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)
        self.first_step_unix: float | None = None
        self.first_step_cpu_s: float | None = None  # CPU time of the process until then, s
        self.start: Any = None  # the bench's data at the first call, whole
        self.model: Any = None
        self.stepped_sim_s = 0.0
        self._rows: list[Any] = []  # chunks of recorded call starts (see _record_start)
        self.n_calls = 0  # recorded calls
        raw_step = mujoco.mj_step

        def mj_step(m: Any, d: Any, nstep: int = 1) -> None:
            if self.first_step_unix is None:
                self.first_step_unix = time.time()
                self.first_step_cpu_s = time.process_time()
            if self.model is not m:
                # A new scene (pour vs bench): replay what the last one stepped.
                self.model, self.start = m, self._snapshot(m, d)
                self._rows, self.n_calls = [], 0
                self._width = mujoco.mj_stateSize(m, self.spec)
            self._record_start(m, d, nstep)
            self.stepped_sim_s += nstep * m.opt.timestep
            raw_step(m, d, nstep=nstep)

        self._raw_step = raw_step
        mujoco.mj_step = clock.wrap("physics", mj_step)
        mujoco.mj_forward = clock.wrap("physics", mujoco.mj_forward)
        # A motion played back kinematically poses the bench's arm and finds its contacts
        # (sim.physics.BenchPhysics.pose_arm): physics too, on the bench's model only (the IK's
        # arm-only model calls mj_kinematics as well, and that is IK).
        self.poses = 0
        self.pose_wall_s = 0.0

        def posed(spent: float, spent_cpu: float) -> None:
            self.pose_wall_s += spent

        for name in ("mj_kinematics", "mj_collision"):
            raw, timed = getattr(mujoco, name), clock.wrap("physics", getattr(mujoco, name), posed)

            def on_bench(m: Any, d: Any, _raw: Any = raw, _timed: Any = timed, _name: str = name) -> None:
                if m is not self.model:
                    return _raw(m, d)
                if _name == "mj_collision":
                    self.poses += 1
                return _timed(m, d)

            setattr(mujoco, name, on_bench)

    def _snapshot(self, m: Any, d: Any) -> Any:
        snap = self.mujoco.MjData(m)
        self.mujoco.mj_copyData(snap, m, d)
        return snap

    def _record_start(self, m: Any, d: Any, nstep: int) -> None:
        """One row per call: [state | nstep, timestep, noslip iterations | tree_asleep | tree
        sleep policy] (the model options the lab changes between calls: the step of the finer
        held steps, NoSlip while a wide vessel is held; and the trees' sleep)."""
        i = self.n_calls % self._CHUNK
        if i == 0:
            self._rows.append(self.np.empty((self._CHUNK, self._width + 3 + 2 * m.ntree)))
        row = self._rows[-1][i]
        w = self._width
        self.mujoco.mj_getState(m, d, row[:w], self.spec)
        row[w : w + 3] = (nstep, m.opt.timestep, m.opt.noslip_iterations)
        row[w + 3 : w + 3 + m.ntree] = d.tree_asleep
        row[w + 3 + m.ntree :] = m.tree_sleep_policy
        self.n_calls += 1

    def replay(self) -> tuple[float, float | None]:
        """Wall time of bare mj_step over the recorded calls, with the trial's controls, steps,
        NoSlip and sleep: the trial's own physics and nothing else. The replay runs on from each
        call's end, and is put back at the trial's recorded state only where the trial's next
        call did not start where the replay stands (a kinematic pose, a put-down, a reset moved
        the bench between two calls); putting it back is not timed. Also returns the share of
        calls that needed it."""
        if self.model is None or not self.n_calls:
            return 0.0, None
        mujoco, np, m, w, nt = self.mujoco, self.np, self.model, self._width, self.model.ntree
        qpos, qvel = self._slice(mujoco.mjtState.mjSTATE_QPOS), self._slice(mujoco.mjtState.mjSTATE_QVEL)
        user = self._user_parts()
        d = mujoco.MjData(m)
        step, clock = self._raw_step, time.perf_counter
        kept = (m.opt.timestep, m.opt.noslip_iterations, m.tree_sleep_policy.copy())
        spent, reseated = 0.0, 0
        try:
            for k, row in enumerate(self._recorded()):
                # Where the replay stands is where the trial was, but for the last bits (the
                # masses of the vessels are the trial's last ones): 1 um, 0.1 mm/s.
                if k == 0 or not (np.allclose(d.qpos, row[qpos], rtol=0.0, atol=1e-6) and np.allclose(d.qvel, row[qvel], rtol=0.0, atol=1e-4)):
                    mujoco.mj_setState(m, d, row[:w], self.spec)
                    d.tree_asleep[:] = row[w + 3 : w + 3 + nt]
                    reseated += 1
                else:
                    for part, name in user:
                        getattr(d, name)[:] = row[part]
                m.opt.timestep, m.opt.noslip_iterations = float(row[w + 1]), int(row[w + 2])
                m.tree_sleep_policy[:] = row[w + 3 + nt :]
                t0 = clock()
                step(m, d, nstep=int(row[w]))
                spent += clock() - t0
        finally:
            m.opt.timestep, m.opt.noslip_iterations = kept[0], kept[1]
            m.tree_sleep_policy[:] = kept[2]
        return spent, reseated / self.n_calls

    def _recorded(self) -> Any:
        """The recorded rows, one per call, in order."""
        for k in range(self.n_calls):
            yield self._rows[k // self._CHUNK][k % self._CHUNK]

    def _user_parts(self) -> list[tuple[slice, str]]:
        """What the lab sets between two calls without moving the bench: (where in a row, the
        mjData field)."""
        bits = self.mujoco.mjtState
        return [(self._slice(bit), name) for bit, name in ((bits.mjSTATE_CTRL, "ctrl"), (bits.mjSTATE_QFRC_APPLIED, "qfrc_applied"), (bits.mjSTATE_EQ_ACTIVE, "eq_active"))]

    def _slice(self, bit: Any) -> slice:
        """Where one component of the recorded state lies in a row (mjtState's bit order)."""
        offset = 0
        for b in range(int(self.mujoco.mjtState.mjNSTATE)):
            one = 1 << b
            if not self.spec & one:
                continue
            size = self.mujoco.mj_stateSize(self.model, one)
            if one == int(bit):
                return slice(offset, offset + size)
            offset += size
        raise ValueError(f"state component {bit} is not recorded")

    def replay_from_first_state_wall_s(self) -> float:
        """The earlier baseline: the recorded controls replayed from the first call's state only.
        Its arm never goes where the trial's kinematic poses put it, so with friction grasps it
        holds nothing and steps a cheaper bench: kept for comparison, not as the denominator."""
        if self.model is None:
            return 0.0
        d, m, w = self.start, self.model, self._width
        step, user = self._raw_step, self._user_parts()
        t0 = time.perf_counter()
        for row in self._recorded():
            for part, name in user:
                getattr(d, name)[:] = row[part]
            step(m, d, nstep=int(row[w]))
        return time.perf_counter() - t0


def _instrument(clock: _Clock, refresh_ms: list[tuple[float, float]]) -> None:
    """Time the parts of the trial (imports what the trial's runner imports anyway)."""
    import agents.chemistry_model as agent_chem
    import agents.loop.trial as loop_trial
    import agents.perception.observer as observer
    import agents.policies as policies
    import agents.safety.gate as gate
    import memory.bank as bank
    import sim.chemistry as sim_chem
    import sim.lab as lab
    import sim.robot as robot

    clock.patch(lab, "capture", "rendering")
    clock.patch(lab, "offscreen_renderer", "rendering")
    clock.patch(lab.Lab, "execute", "lab_control")
    for name in ("solve", "line"):
        clock.patch(robot.ArmKinematics, name, "robot_ik")
    clock.patch(sim_chem, "_solve", "chemistry")
    clock.patch(agent_chem, "_solve", "chemistry")
    clock.patch(observer.Observer, "refresh", "observer", on_done=lambda s, c: refresh_ms.append((s * 1000.0, c * 1000.0)))
    for name in ("initial_state", "update"):
        clock.patch(observer.Observer, name, "observer")
    clock.patch(gate, "check", "gate_and_policy")
    make_policy = policies.make_policy

    def timed_policy(*a: Any, **kw: Any) -> Any:
        policy = make_policy(*a, **kw)
        policy.propose = clock.wrap("gate_and_policy", policy.propose)
        return policy

    policies.make_policy = timed_policy
    for name in ("retrieve", "record_step", "record_trial", "finish_trial", "maintain", "feedback", "flush"):
        clock.patch(bank.ExperienceBank, name, "bank")
    try:
        import agents.evolution.strategist as strategist

        clock.patch(strategist.Strategist, "extract", "bank")
    except ImportError:  # pragma: no cover - the Strategist moved
        pass
    clock.patch(loop_trial, "camera_payload", "recording")
    try:
        import recordings.writer as writer

        for name in ("write", "close"):
            clock.patch(writer.RecordingWriter, name, "recording")
    except ImportError:  # pragma: no cover
        pass


def child_main(command: Callable[[list[str]], int], argv: list[str]) -> int:
    """Run ``command(ARGV)`` (``labconsole.cli.main``: ``labconsole run ...``) timed; print its
    figures on one marked line of stdout."""
    clock = _Clock()
    physics = _Physics(clock)  # mujoco is the first thing the lab imports anyway
    refresh_ms: list[tuple[float, float]] = []
    timing: dict[str, float] = {}
    import labconsole.session as session

    runner = session.Session.runner

    def instrumented_runner(self: Any, *a: Any, **kw: Any) -> Any:
        _instrument(clock, refresh_ms)
        return runner(self, *a, **kw)

    session.Session.runner = instrumented_runner
    time_the_trial(timing)
    motion = _count_motion()
    profile_to = os.environ.get("LABCONSOLE_BENCH_PROFILE")
    captured = _CapturedStdout()
    with captured:
        if profile_to:
            import cProfile

            prof = cProfile.Profile()
            rc = prof.runcall(command, argv)
            prof.dump_stats(profile_to)
        else:
            rc = command(argv)
    if rc not in (0, 3) or "trial_wall_s" not in timing:
        sys.stderr.write(captured.text)
        return rc or 1
    result = json.loads(captured.text.strip().splitlines()[-1])
    wall = timing["trial_wall_s"]
    timed = sum(clock.total.values())
    clock.total["other"] += max(0.0, wall - timed)
    clock.cpu["other"] += max(0.0, timing["trial_cpu_s"] - sum(clock.cpu.values()))
    heavy = sorted(m for m in ("textual", "rerun", "matplotlib", "ray", "scipy", "torch") if m in sys.modules)
    # The faster of two replays: a benchmark's floor, as timeit takes the best of its repeats.
    (replay_wall, reseated), again = physics.replay(), physics.replay()[0]
    replay_wall = min(replay_wall, again)
    figures = {
        "seed": result.get("seed"), "success": result.get("success"), "lab_time_s": result.get("lab_time_s"),
        "trial_wall_s": round(wall, 4), "trial_cpu_s": round(timing["trial_cpu_s"], 4),
        "first_step_unix": physics.first_step_unix, "startup_cpu_s": physics.first_step_cpu_s,
        "breakdown_s": {c: round(v, 4) for c, v in clock.total.items()},
        "breakdown_cpu_s": {c: round(v, 4) for c, v in clock.cpu.items()},
        "observer_refresh_ms": [round(ms, 1) for ms, _ in refresh_ms],
        "observer_refresh_cpu_ms": [round(ms, 1) for _, ms in refresh_ms],
        "mj_step_calls": physics.n_calls, "stepped_sim_s": round(physics.stepped_sim_s, 3),
        "kinematic_poses": physics.poses, "kinematic_pose_wall_s": round(physics.pose_wall_s, 4),
        "motion_lab_s": round(motion["physics_s"], 3),
        "raw_replay_wall_s": round(replay_wall, 4), "raw_replay_reseated_share": None if reseated is None else round(reseated, 4),
        "raw_replay_from_first_state_wall_s": round(physics.replay_from_first_state_wall_s(), 4),
        "heavy_modules_loaded": heavy,
    }
    print(_MARK + json.dumps(figures))
    return 0


def time_the_trial(timing: dict[str, float]) -> None:
    """``labconsole.session.run_trial`` timed from now on: its wall and CPU seconds into
    ``timing`` (``trial_wall_s``, ``trial_cpu_s``) when it returns or raises."""
    import labconsole.session as session

    trial = session.run_trial

    def timed_trial(*a: Any, **kw: Any) -> Any:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            return trial(*a, **kw)
        finally:
            timing["trial_wall_s"] = time.perf_counter() - t0
            timing["trial_cpu_s"] = time.process_time() - c0

    session.run_trial = timed_trial


def _count_motion() -> dict[str, float]:
    """Lab seconds the lab advanced with physics on (what the limit's mj_step has to cover)."""
    out = {"physics_s": 0.0}
    import sim.physics as ph

    advance = ph.BenchPhysics.advance

    def counted(self: Any, duration_s: float, *, physics: bool = True, **kw: Any) -> None:
        t0 = self.t_lab
        try:
            advance(self, duration_s, physics=physics, **kw)
        finally:
            if physics:
                out["physics_s"] += self.t_lab - t0

    ph.BenchPhysics.advance = counted
    return out


class _CapturedStdout:
    """The trial's own JSON goes to a buffer; the benchmark prints its one marked line."""

    def __enter__(self) -> "_CapturedStdout":
        import io

        self._old, self._buf = sys.stdout, io.StringIO()
        sys.stdout = self._buf
        return self

    def __exit__(self, *exc: object) -> None:
        sys.stdout = self._old
        self.text = self._buf.getvalue()
