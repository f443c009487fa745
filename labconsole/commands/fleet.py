"""``labconsole fleet``: N labs with different hidden profiles learn at once into one bank.

    labconsole fleet --labs 4 --trials 20 --cluster ray --memory runs/fleet.duckdb --json

Each lab (``lab-1`` ... ``lab-N``, profile seed = its number) runs T pH trials on the chemistry
bench by default; all of them share one experience bank, whose single writer serves every
lab's retrieve / maintain / feedback. Prints per lab the first and last windows, what the bank
holds per kind and lab, how often a record helped another lab than its own, and the writer's
calls per second. docs/cluster.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def register(subparsers: Any) -> None:
    from labconsole.cluster import add_cluster_argument

    p = subparsers.add_parser("fleet", help="N labs learn at once into one shared experience bank (one writer); per-lab curves and transfer",
                              description="Run N labs with different hidden profiles at once, sharing one experience bank through "
                                          "its single writer; print each lab's first/last windows, the bank by kind and lab, and the "
                                          "writer's throughput.")
    p.add_argument("--labs", type=int, default=3, help="number of labs (default 3): lab-1 ... lab-N, profile seed = the lab's number")
    p.add_argument("--trials", type=int, default=10, help="trials per lab (default 10)")
    p.add_argument("--first-lab", type=int, default=1, metavar="K", help="number of the first lab (default 1): lab-K ... lab-(K+N-1)")
    p.add_argument("--seed", type=int, default=1, help="run seed: each trial's goal and sample (default 1)")
    p.add_argument("--lab", choices=["chemistry", "mujoco"], default="chemistry", help="chemistry (default, ~1 s a trial) or mujoco")
    p.add_argument("--method", choices=["labevolver", "inner"], default="labevolver", help="labevolver (default) or inner (no experience)")
    p.add_argument("--policy", choices=["planner", "llm"], default="planner", help="the Operator: planner (offline, default) or llm (the --llm-* endpoint)")
    p.add_argument("--strategist", choices=["deterministic", "llm"], default="deterministic", help="experience extractor (llm: texts by the --llm-* endpoint)")
    p.add_argument("--max-steps", type=int, default=120, help="give up a trial after this many Operator steps (default 120)")
    p.add_argument("--new-bottle-every", type=int, default=0, metavar="K", help="drift: a new bottle every K trials in each lab (default 0)")
    p.add_argument("--memory", metavar="PATH", default=None,
                   help="the shared bank (DuckDB); an existing bank is joined (default: a temporary one)")
    p.add_argument("--window", type=int, default=5, help="trials in each lab's first/last windows (default 5)")
    p.add_argument("--target", type=float, default=None, metavar="PH", help="fix the target pH of every trial (default: drawn per trial)")
    from labconsole.arguments import add_variant_argument

    add_variant_argument(p, repeat="lab conditions met in turn, one per trial: lab k starts at the k-th, so each is met first by one lab "
                                   "and later by the others (MuJoCo lab)")
    p.add_argument("--compare-alone", action="store_true", help="also run each lab alone (its own bank, the same trials) and compare each lab's "
                   "first meeting with a condition another lab met before: intercepts and success, fleet against alone")
    p.add_argument("--curves", action="store_true", help="include every lab's per-trial rows")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from labconsole.commands._llm_args import add_llm_arguments

    add_llm_arguments(p)
    add_cluster_argument(p)
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    from labconsole.cluster import ClusterError
    from labconsole.experiments.fleet import FleetConfig, run_fleet

    for name in ("labs", "trials", "window"):
        if getattr(args, name) < 1:
            print(f"labconsole fleet: --{name} must be at least 1", file=sys.stderr)
            return 2
    if args.memory:
        from labconsole.commands._checks import check_bank

        check_bank(args.memory)
    from agents.policies.cassette import CassetteError
    from labconsole.commands._llm_args import close_cassette, llm_from_args, open_cassette

    try:
        llm = llm_from_args(args) if args.policy == "llm" or args.strategist == "llm" else {}
        if (args.llm_record or args.llm_replay) and not llm:
            raise ValueError("--llm-record/--llm-replay need a model to record: --policy llm or --strategist llm")
        if (args.llm_record or args.llm_replay) and args.cluster != "local":
            raise ValueError("a fleet records or replays its model requests with --cluster local only: on Ray the labs reach the shared "
                             "bank in a different order every run, so the requests would differ")
        cassette = open_cassette(args)
    except (ValueError, CassetteError) as exc:
        print(f"labconsole fleet: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    turns = tuple(tuple(v) for v in args.variant)
    lab = args.lab
    if turns and lab == "chemistry":
        lab = "mujoco"
        print("labconsole fleet: lab variants need the MuJoCo lab: running --lab mujoco", file=sys.stderr)
    from labconsole.session import goal_for

    cfg = FleetConfig(labs=args.labs, trials=args.trials, seed=args.seed, lab=lab, method=args.method, first_lab=args.first_lab,
                      new_bottle_every=args.new_bottle_every, goal=goal_for("ph", target=args.target), fixed_target=args.target is not None,
                      variants=turns[0] if len(turns) == 1 else (), variant_turns=turns if len(turns) > 1 else (), assistant=args.assistant,
                      policy=args.policy, strategist=args.strategist, llm=llm, max_steps=args.max_steps)
    bar = None
    if not args.quiet:
        from labconsole.cluster.progress import ClusterProgress

        bar = ClusterProgress(cfg.labs * cfg.trials, cfg.labs, label="trials", rows_per_unit=cfg.trials)
    try:
        run = run_fleet(cfg, cluster=args.cluster, memory=args.memory, workdir=args.cluster_dir,
                        on_row=bar.row if bar is not None else None, cassette=cassette)
    except ClusterError as exc:
        print(f"labconsole fleet: {exc}", file=sys.stderr)
        return 1
    finally:
        if bar is not None:
            bar.close()
    if close_cassette(cassette, "labconsole fleet"):
        return 1
    out = run.to_dict(window=args.window, curves=args.curves)
    if args.compare_alone:
        from labconsole.experiments.fleet import compare_alone, run_alone

        out["compared_alone"] = compare_alone(run, run_alone(cfg))
    if not args.memory:
        out["memory"] = None  # it was temporary
    if args.json:
        print(json.dumps(out, indent=2, default=str))
    else:
        print(format_fleet(out))
    for lab_id, error in run.failed.items():
        print(f"labconsole fleet: {lab_id} failed: {error}", file=sys.stderr)
    return 1 if run.failed else 0


def format_fleet(out: dict[str, Any]) -> str:
    lines = [f"fleet of {len(out['labs'])} labs on {out['cluster'].get('executor')}: {out['wall_s']:.0f} s wall"]
    lines.append(f"{'lab':<8} {'trials':>6}  {'first adds':>10} {'last adds':>9}  {'first lab s':>11} {'last lab s':>10}  {'ok last':>7}")
    for lab_id, s in out["labs"].items():
        f, l = s["first"], s["last"]
        fmt = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
        lines.append(f"{lab_id:<8} {s['trials']:>6}  {fmt(f['additions'], '>10.2f')} {fmt(l['additions'], '>9.2f')}  "
                     f"{fmt(f['lab_time_s'], '>11.0f')} {fmt(l['lab_time_s'], '>10.0f')}  {fmt(l['success'], '>7.2f')}")
    lines.append("bank records by kind and lab: " + ", ".join(f"{r['kind']}/{r['lab_id']}: {r['n']}" for r in out["bank"]["records"]))
    scope = lambda same: "any lab (physics)" if same is None else "same" if same else "other"  # noqa: E731
    lines.append("upvotes by kind (same lab / other lab / a physics record of no lab): "
                 + ", ".join(f"{r['kind']} {scope(r['same_lab'])}: {r['n']}" for r in out["bank"]["upvotes"]))
    if "compared_alone" in out:
        c = out["compared_alone"]
        lines.append(f"first meetings after another lab met the condition: {len(c['pairs'])}; intercepts fleet {c['fleet_intercepts']} vs alone "
                     f"{c['alone_intercepts']} (share {c['intercept_share']}); reached the goal fleet {c['fleet_successes']} vs alone {c['alone_successes']}")
        for p in c["pairs"]:
            lines.append(f"  {p['lab_id']} trial {p['trial']} {p['variant']}: intercepts {p['fleet_intercepts']} (alone {p['alone_intercepts']}), "
                         f"goal {'yes' if p['fleet_success'] else 'no'} (alone {'yes' if p['alone_success'] else 'no'})")
    w = out["writer"]
    lines.append(f"bank writer: {w['calls']} calls, {w['calls_per_busy_s']} calls per busy second")
    if out.get("memory"):
        lines.append(f"shared bank: {out['memory']} (labconsole sql ... --memory {out['memory']})")
    return "\n".join(lines)
