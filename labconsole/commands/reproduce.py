"""``labconsole reproduce``: every experiment of the paper's tables, one command.

    labconsole reproduce --out results/ --quick
    labconsole reproduce --out docs/results --cluster ray

Writes ``OUT/report.md`` (each paper table with the measured numbers beside it, the command, the
commit), PNG plots and ``OUT/results.json`` (one row per trial). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

EXPERIMENTS = ("pour", "transfer", "ph", "ph_transfer", "phec", "variants", "memory")


def register(subparsers: Any) -> None:
    from labconsole.cluster import add_cluster_argument

    p = subparsers.add_parser(
        "reproduce",
        help="run the paper's experiments on the MuJoCo lab; write report.md, plots and results.json",
        description="Run every experiment of the paper's tables (pouring, liquid transfer, pH 5 per method, pH transfer, "
                    "pH-EC none/partial/full, memory after a mixed stream) and write OUT/report.md with the paper's "
                    "figures beside the measured ones, PNG plots and OUT/results.json.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for report.md, the plots and results.json (created)")
    p.add_argument("--quick", action="store_true", help="fewer trials per experiment: a quick report (137 s wall on 2 quiet cores with --cluster ray; the wall time is printed at the end)")
    p.add_argument("--max-trials", type=int, default=None, metavar="N", help="cap every experiment at N trials (a smoke run of the command)")
    p.add_argument("--only", default=None, metavar="NAME,...", help=f"only these experiments: {', '.join(EXPERIMENTS)}")
    p.add_argument("--lab-id", default="lab-1", help="which lab (its hidden profile; default lab-1)")
    from labconsole.arguments import add_variant_argument

    add_variant_argument(p, repeat="several lab conditions: the variants experiment meets each (default: every variant alone)")
    p.add_argument("--profile-seed", type=int, default=0, help="seed of the lab's hidden profile (default 0)")
    p.add_argument("--merge", nargs="+", default=None, metavar="RESULTS",
                   help="run nothing: merge these results.json files (runs done apart, e.g. the long memory stream) into one "
                        "OUT/report.md, plots and results.json")
    add_cluster_argument(p)
    p.set_defaults(func=handle)


def merge(paths: list[str], out: str) -> int:
    """Fold several runs' results.json into one report."""
    import json
    from pathlib import Path

    from labconsole.experiments import report

    docs = []
    for p in paths:
        try:
            doc = json.loads(Path(p).read_text())
        except (OSError, ValueError) as exc:
            print(f"labconsole reproduce: cannot read {p}: {exc}", file=sys.stderr)
            return 2
        if not isinstance(doc, dict) or not isinstance(doc.get("rows"), list) or not isinstance(doc.get("config"), dict):
            print(f"labconsole reproduce: {p} is not a reproduce results.json (no rows/config)", file=sys.stderr)
            return 2
        docs.append(doc)
    merged = report.merge_docs(docs)
    dst = Path(out)
    dst.mkdir(parents=True, exist_ok=True)
    (dst / "results.json").write_text(json.dumps(merged, indent=1, default=str))
    plots = report.plots(merged["rows"], dst)
    (dst / "report.md").write_text(report.markdown(merged, plots))
    print(f"labconsole reproduce: merged {len(docs)} runs ({len(merged['rows'])} trials) into {out}/report.md", file=sys.stderr)
    return 0


def handle(args: argparse.Namespace) -> int:
    from labconsole.experiments.reproduce import ReproduceConfig, reproduce

    if args.merge:
        return merge(args.merge, args.out)
    only = None
    if args.only:
        only = tuple(x.strip() for x in args.only.split(",") if x.strip())
        bad = [x for x in only if x not in EXPERIMENTS]
        if bad:
            print(f"labconsole reproduce: unknown experiment {', '.join(bad)}; use {', '.join(EXPERIMENTS)}", file=sys.stderr)
            return 2
    if args.max_trials is not None and args.max_trials < 1:
        print("labconsole reproduce: --max-trials must be at least 1", file=sys.stderr)
        return 2
    cfg = ReproduceConfig(out=args.out, quick=args.quick, lab_id=args.lab_id, profile_seed=args.profile_seed, max_trials=args.max_trials, only=only,
                          variants=tuple(tuple(v) for v in args.variant), assistant=args.assistant)

    def progress(ev: Any) -> None:
        r = ev.row
        print(f"[reproduce] {ev.key:<20} #{ev.index:<3} {r.get('task', ''):<5} {r.get('method', ''):<10} "
              f"{'ok  ' if r.get('success') else 'MISS'} {r.get('additions')} additions, {r.get('gate_intercepts')} intercepts, "
              f"{r.get('lab_time_s', 0):.0f} s lab ({r.get('wall_time_s', 0):.1f} s wall) {str(r.get('report', ''))[:70]}", file=sys.stderr, flush=True)

    argv = ["reproduce", "--out", args.out, *(["--quick"] if args.quick else []), *(["--max-trials", str(args.max_trials)] if args.max_trials else []),
            *(["--only", args.only] if args.only else []), *(["--cluster", args.cluster] if args.cluster != "local" else []),
            *(x for v in args.variant for x in ("--variant", ",".join(v))), *(["--assistant", args.assistant] if args.assistant != "auto" else [])]
    doc = reproduce(cfg, cluster=args.cluster, cluster_dir=args.cluster_dir, progress=progress, argv=argv)
    print(f"labconsole reproduce: wrote {args.out}/report.md, results.json and the plots ({len(doc['summary'])} experiments) in {doc['wall_s']:.0f} s wall time", file=sys.stderr)
    return 1 if doc["failed_units"] else 0
