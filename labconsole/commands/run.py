"""``labconsole run``: one trial, in the console (default) or headless with a JSON summary."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from agents.goals import TASKS, Goal
from agents.methods import METHODS


def add_trial_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments shared by ``run`` and ``evolve``."""
    p.add_argument("--task", choices=TASKS, default="ph", help="ph (target pH), phec (pH and EC), pour (mass of a liquid); default ph")
    p.add_argument("--target", type=float, default=None, help="target pH (ph, phec); default 5.0")
    p.add_argument("--tolerance", type=float, default=0.2, help="pH tolerance (default 0.2)")
    p.add_argument("--target-ec", type=float, default=None, metavar="US_CM", help="target EC in uS/cm (phec; default 300)")
    p.add_argument("--ec-tolerance", type=float, default=30.0, metavar="US_CM", help="EC tolerance in uS/cm (default 30)")
    p.add_argument("--liquid", default="water", help="liquid to pour (pour): water, sucrose_50, olive_oil")
    p.add_argument("--mass", type=float, default=None, metavar="G", help="target mass in g (pour; default 20)")
    p.add_argument("--method", choices=sorted(METHODS), default="labevolver", help="act | react | inner | labevolver (default)")
    p.add_argument("--policy", choices=["planner", "llm"], default="planner", help="planner (offline, default) or llm (OpenAI-compatible endpoint)")
    p.add_argument("--seed", type=int, default=1, help="trial seed (noise, starting state); default 1")
    p.add_argument("--lab-id", default="lab-1", help="which lab: its hidden profile persists per id (default lab-1)")
    p.add_argument("--profile-seed", type=int, default=0, help="seed of the lab's hidden profile (default 0)")
    p.add_argument("--memory", metavar="PATH", default=os.environ.get("LABCONSOLE_MEMORY"), help="DuckDB experience bank (created if missing; default $LABCONSOLE_MEMORY)")
    p.add_argument("--max-steps", type=int, default=120, help="give up after this many Operator steps (default 120)")
    llm = p.add_argument_group("LLM policy (any OpenAI-compatible chat-completions endpoint)")
    llm.add_argument("--llm-base-url", default=os.environ.get("LABCONSOLE_LLM_BASE_URL", "http://127.0.0.1:8080/v1"), help="base URL (default $LABCONSOLE_LLM_BASE_URL or http://127.0.0.1:8080/v1)")
    llm.add_argument("--llm-model", default=os.environ.get("LABCONSOLE_LLM_MODEL", "default"), help="model name (default $LABCONSOLE_LLM_MODEL)")
    llm.add_argument("--llm-api-key-env", default="OPENAI_API_KEY", help="environment variable that holds the API key (default OPENAI_API_KEY)")
    llm.add_argument("--llm-timeout", type=float, default=60.0, help="seconds per request (default 60)")


def goal_from_args(args: argparse.Namespace) -> Goal:
    if args.task == "ph":
        return Goal(task="ph", target_ph=5.0 if args.target is None else args.target, ph_tolerance=args.tolerance)
    if args.task == "phec":
        return Goal(task="phec", target_ph=6.0 if args.target is None else args.target, ph_tolerance=args.tolerance, target_ec_us_cm=300.0 if args.target_ec is None else args.target_ec, ec_tolerance_us_cm=args.ec_tolerance)
    return Goal(task="pour", liquid=args.liquid, target_mass_g=20.0 if args.mass is None else args.mass)


def spec_from_args(args: argparse.Namespace, **overrides: Any):
    from labconsole.session import RunSpec

    llm = {}
    if args.policy == "llm":
        llm = {"base_url": args.llm_base_url, "model": args.llm_model, "api_key": os.environ.get(args.llm_api_key_env, ""), "timeout_s": args.llm_timeout}
    fields = dict(goal=goal_from_args(args), method=args.method, policy=args.policy, seed=args.seed, lab_id=args.lab_id, profile_seed=args.profile_seed, memory=args.memory, record=getattr(args, "record", None), llm=llm, max_steps=args.max_steps)
    fields.update(overrides)
    return RunSpec(**fields)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("run", help="run one trial (opens the console unless --headless)", description="Run one trial on the embedded lab. Without --headless the console opens on it; with --headless --json one JSON summary goes to stdout and progress to stderr.")
    add_trial_arguments(p)
    p.add_argument("--record", metavar="PATH", default=None, help="MCAP recording: a .mcap file, or a folder for one file per trial")
    p.add_argument("--headless", action="store_true", help="no UI: run to the end and print a summary")
    p.add_argument("--json", action="store_true", help="with --headless: print the summary as one JSON object")
    p.add_argument("--approval", choices=["always", "risky", "never"], default=None, help="approval mode in the console (default risky); headless runs use never")
    p.add_argument("--no-camera-events", action="store_true", help="do not put camera frames on the event stream (smaller recordings)")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    try:
        spec = spec_from_args(args, camera_events=not args.no_camera_events)
    except ValueError as exc:
        print(f"labconsole run: {exc}", file=sys.stderr)
        return 2
    if not args.headless:
        from labconsole.app import run_console

        return run_console(spec, approval=args.approval or "risky")
    if args.approval not in (None, "never"):
        print("labconsole run: --headless has no one to ask; use --approval never (the default) or drop --headless", file=sys.stderr)
        return 2
    return run_headless(spec, as_json=args.json)


def run_headless(spec: Any, as_json: bool) -> int:
    from labconsole.progress import StderrProgress
    from labconsole.session import Session, run_trial

    session = Session(lab_id=spec.lab_id, profile_seed=spec.profile_seed, memory=spec.memory)
    try:
        progress = StderrProgress()
        result = run_trial(session, spec, subscribers=[progress])
    finally:
        session.close()
    summary = result.to_dict()
    if as_json:
        print(json.dumps(summary))
    else:
        width = max(len(k) for k in summary)
        for key, value in summary.items():
            print(f"{key.ljust(width)}  {value}")
    return 0  # the run completed; whether the goal was reached is in the summary
