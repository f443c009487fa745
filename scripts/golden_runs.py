"""Golden runs: headless trials and a 30-trial evolve curve, normalised for comparison.

A refactor or a speed-up must not change what the agent does. This script runs the headless
`labconsole run` JSON for tasks ph, phec, pour and seeds 1-3, and the 30-trial `labconsole
evolve` curve for seed 1, drops what legitimately differs between runs (wall times, trial ids,
file paths) and writes one JSON file. Compare two such files with `--compare A B`.

    python scripts/golden_runs.py --out runs/golden-before.json
    python scripts/golden_runs.py --compare runs/golden-before.json runs/golden-after.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

VOLATILE = {"trial_id", "wall_time_s", "recording", "memory", "wall_s", "trials_per_s"}


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in VOLATILE and "wall" not in k}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _labconsole(*args: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "labconsole.cli", *args],
        capture_output=True, text=True,
    )
    # `run` exits 3 for a trial that ran to its end without reaching its goal: still a golden run.
    if out.returncode not in (0, 3):
        raise subprocess.CalledProcessError(out.returncode, out.args, out.stdout, out.stderr)
    return json.loads(out.stdout)


def collect(evolve_trials: int) -> dict:
    runs = {}
    for task in ("ph", "phec", "pour"):
        for seed in (1, 2, 3):
            key = f"run/{task}/seed{seed}"
            print(key, file=sys.stderr, flush=True)
            # A fresh bank each: the default one (the person's) would carry what earlier runs
            # learned into these, and two golden runs at once would wait on its lock.
            with tempfile.TemporaryDirectory() as tmp:
                runs[key] = _strip(_labconsole("run", "--task", task, "--seed", str(seed),
                                               "--memory", str(Path(tmp) / "bank.duckdb"), "--headless", "--json"))
    with tempfile.TemporaryDirectory() as tmp:
        print(f"evolve/{evolve_trials}", file=sys.stderr, flush=True)
        runs[f"evolve/seed1/{evolve_trials}"] = _strip(_labconsole(
            "evolve", "--task", "ph", "--trials", str(evolve_trials), "--seed", "1",
            "--memory", str(Path(tmp) / "bank.duckdb"), "--json", "--quiet"))
    return runs


def compare(a: Path, b: Path) -> int:
    left, right = json.loads(a.read_text()), json.loads(b.read_text())
    bad = [k for k in sorted(set(left) | set(right)) if left.get(k) != right.get(k)]
    for key in bad:
        print(f"DIFFERS {key}\n  {left.get(key)}\n  {right.get(key)}")
    print(f"{len(left) - len(bad)} of {len(left)} golden runs identical")
    return 1 if bad else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the normalised runs here")
    parser.add_argument("--evolve-trials", type=int, default=30)
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    args = parser.parse_args()
    if args.compare:
        return compare(*args.compare)
    if not args.out:
        parser.error("--out or --compare is required")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(collect(args.evolve_trials), indent=1, sort_keys=True))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
