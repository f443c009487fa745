"""``labconsole reproduce``: every experiment of the paper's tables, one command.

    labconsole reproduce --out results/ --quick
    labconsole reproduce --out docs/results --cluster ray
    labconsole reproduce --out runs/backbones --only ph --quick --models smollm2,gemma3 --llm-record runs/ph.cassette.json

Writes ``OUT/report.md`` (each paper table with the measured numbers beside it, the command, the
commit), PNG plots and ``OUT/results.json`` (one row per trial). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterator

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
    p.add_argument("--out", required=True, metavar="DIR", help="folder for report.md, the plots and results.json (created; never through a symlink; "
                   "a folder that holds a report already is refused unless --force)")
    p.add_argument("--force", action="store_true", help="replace the report files already in DIR (each written whole, then renamed)")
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
    p.add_argument("--compare", nargs=2, default=None, metavar=("RESULTS", "RESULTS"),
                   help="run nothing: say whether two results.json agree row for row (a cassette replay and its recording), wall-clock "
                        "figures aside, or name the first difference (exit 0 same, 1 different)")
    add_model_arguments(p)
    add_cluster_argument(p)
    p.set_defaults(func=handle)


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    """Who operates the trials: the planner, one endpoint (--policy llm), or the backbone table."""
    from labconsole.commands._llm_args import add_llm_arguments

    p.add_argument("--policy", choices=["planner", "llm"], default="planner", help="the Operator of every trial: planner (default) or llm (the --llm-* endpoint)")
    p.add_argument("--strategist", choices=["deterministic", "llm"], default="deterministic",
                   help="the LabEvolver streams' experience extractor (llm: texts by the stream's model, or the --llm-* endpoint)")
    p.add_argument("--models", default=None, metavar="NAME,...",
                   help="the backbone table: the pH 5 experiment once more per model, beside the planner's. smollm2 and gemma3 are the "
                        "bundled local models (served on 127.0.0.1 for the run); others are [models.NAME] entries of --models-file")
    p.add_argument("--models-file", default=None, metavar="TOML", help="endpoint configs (default $LABCONSOLE_MODELS or ~/.config/labconsole/models.toml; docs/agents.md)")
    p.add_argument("--llm-max-steps", type=int, default=120, metavar="N", help="Operator steps a model's trial may take (default 120, as the planner's)")
    p.add_argument("--llm-threads", type=int, default=2, metavar="N", help="CPU threads of each local model's server (default 2)")
    add_llm_arguments(p)


def model_fields(args: argparse.Namespace) -> tuple[dict[str, Any], list[Any]]:
    """The config's model fields from the flags, and the --models endpoints (not yet served).
    Raises ValueError (EndpointError, CassetteError) saying what is wrong."""
    from labconsole.commands._llm_args import llm_from_args
    from labconsole.llm_endpoints import pick

    if args.llm_record and args.llm_replay:
        raise ValueError("--llm-record and --llm-replay exclude each other: record a run, then replay it")
    if args.llm_record and Path(args.llm_record).exists():
        raise ValueError(f"{args.llm_record} exists; a cassette is never replaced silently: give another file, or delete it first")
    if args.llm_replay and not Path(args.llm_replay).is_file():
        raise ValueError(f"no cassette at {args.llm_replay}")
    if args.llm_max_steps < 1:
        raise ValueError("--llm-max-steps must be at least 1")
    names = [n.strip() for n in args.models.split(",") if n.strip()] if args.models else []
    endpoints = pick(names, args.models_file) if names else []
    uses_llm = args.policy == "llm" or args.strategist == "llm"
    return {"policy": args.policy, "strategist": args.strategist, "llm": llm_from_args(args) if uses_llm else {}, "llm_max_steps": args.llm_max_steps,
            "llm_record": args.llm_record, "llm_replay": args.llm_replay}, endpoints


@contextmanager
def models_served(cfg: Any, endpoints: list[Any], threads: int) -> Iterator[Any]:
    """``cfg`` with each model's settings, the local ones served while the block runs (a replay
    serves nothing: it never asks a model)."""
    from labconsole.llm_endpoints import served

    if cfg.llm_replay:
        # Never reached: a replaying client opens no connection (RFC 6761's .invalid, to be sure).
        live = [replace(e, base_url=e.base_url or "http://replay.invalid/v1") for e in endpoints]
        yield replace(cfg, models={e.name: e.policy_options() for e in live}, endpoints={e.name: e.to_dict() for e in endpoints})
        return
    with served(endpoints, threads=threads) as live:
        yield replace(cfg, models={e.name: e.policy_options() for e in live}, endpoints={e.name: e.to_dict() for e in endpoints})


def merge(paths: list[str], out: str, force: bool = False) -> int:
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
    if (problem := output_problem(out, force, paths)) is not None:
        print(f"labconsole reproduce: {problem}", file=sys.stderr)
        return 2
    merged = report.merge_docs(docs)
    from labconsole.outputs import check_folder

    report.write(check_folder(out), merged, merged["rows"], force=force, inputs=paths)
    print(f"labconsole reproduce: merged {len(docs)} runs ({len(merged['rows'])} trials) into {out}/report.md", file=sys.stderr)
    return 0


#: What two runs of the same trials never share: the wall clock, the random trial ids, paths.
UNSHARED = frozenset({"trial_id", "wall_time_s", "wall_s", "wall_s_per_trial", "s_per_step", "command", "commit", "recording", "out",
                      "llm_record", "llm_replay", "base_url"})


def comparable(doc: Any) -> Any:
    """``doc`` without the fields in ``UNSHARED`` (at any depth)."""
    if isinstance(doc, dict):
        return {k: comparable(v) for k, v in doc.items() if k not in UNSHARED}
    if isinstance(doc, list):
        return [comparable(v) for v in doc]
    return doc


def compare(a: str, b: str) -> int:
    """Whether two results.json agree (rows, summary, failed units) but for ``UNSHARED``."""
    import json

    from agents.policies.cassette import first_difference

    docs = []
    for path in (a, b):
        try:
            docs.append(json.loads(Path(path).read_text()))
        except (OSError, ValueError) as exc:
            print(f"labconsole reproduce: cannot read {path}: {exc}", file=sys.stderr)
            return 2
    parts = [{k: comparable(d.get(k)) for k in ("rows", "summary", "failed_units")} for d in docs]
    diff = first_difference(*parts)
    if diff is None:
        n = len(docs[0].get("rows") or [])
        print(f"labconsole reproduce: {a} and {b} agree: {n} rows and the summary, all but the wall-clock figures "
              f"(wall {docs[0].get('wall_s')} s and {docs[1].get('wall_s')} s)")
        return 0
    print(f"labconsole reproduce: {a} and {b} differ at {diff[0]}: {diff[1]}")
    return 1


def output_problem(out: str, force: bool, inputs: list[str]) -> str | None:
    """Why the report cannot be written into ``out`` (before anything runs), or None."""
    from pathlib import Path

    from labconsole.experiments.report import REPORT_FILES
    from labconsole.outputs import OutputError, check_folder, check_output

    folder = Path(out)
    try:
        check_folder(folder, create=False)
        if not folder.is_dir():
            return None  # created when the run starts: nothing in it to replace
        if (folder / "work").is_symlink():
            return f"{folder / 'work'} is a symbolic link; the run's working folder is not used through links: remove it"
        for name in REPORT_FILES:
            check_output(folder / name, inputs=inputs, force=force)
    except OutputError as exc:
        return f"--out {out}: {exc}"
    return None


def handle(args: argparse.Namespace) -> int:
    from labconsole.experiments.reproduce import ReproduceConfig, reproduce

    if args.merge:
        return merge(args.merge, args.out, args.force)
    if args.compare:
        return compare(*args.compare)
    if (problem := output_problem(args.out, args.force, [])) is not None:
        print(f"labconsole reproduce: {problem}", file=sys.stderr)
        return 2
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
    from agents.policies.local_model import LocalModelUnavailable

    try:
        fields, endpoints = model_fields(args)
    except ValueError as exc:
        print(f"labconsole reproduce: {exc}", file=sys.stderr)
        return 2
    cfg = ReproduceConfig(out=args.out, quick=args.quick, lab_id=args.lab_id, profile_seed=args.profile_seed, max_trials=args.max_trials, only=only,
                          variants=tuple(tuple(v) for v in args.variant), assistant=args.assistant, **fields)
    if endpoints and not cfg.wants("ph"):
        print("labconsole reproduce: --models runs the pH 5 experiment per model (the backbone table); add ph to --only", file=sys.stderr)
        return 2
    try:
        with models_served(cfg, endpoints, args.llm_threads) as cfg:
            doc = reproduce(cfg, cluster=args.cluster, cluster_dir=args.cluster_dir, progress=progress, argv=command_line(args), force=args.force)
    except LocalModelUnavailable as exc:
        print(f"labconsole reproduce: {exc}", file=sys.stderr)
        return 1
    print(f"labconsole reproduce: wrote {args.out}/report.md, results.json and the plots ({len(doc['summary'])} experiments) in {doc['wall_s']:.0f} s wall time", file=sys.stderr)
    return 1 if doc["failed_units"] else 0


def progress(ev: Any) -> None:
    """One line per finished trial on stderr (with the model's tokens and parse failures)."""
    r = ev.row
    costs = r.get("llm") or {}
    spent = f", {costs.get('tokens', 0)} tokens, {costs.get('parse_failures', 0)} parse failures" if costs else ""
    print(f"[reproduce] {ev.key:<20} #{ev.index:<3} {r.get('task', ''):<5} {r.get('method', ''):<10} "
          f"{'ok  ' if r.get('success') else 'MISS'} {r.get('additions')} additions, {r.get('gate_intercepts')} intercepts, "
          f"{r.get('lab_time_s', 0):.0f} s lab ({r.get('wall_time_s', 0):.1f} s wall{spent}) {str(r.get('report', ''))[:70]}", file=sys.stderr, flush=True)


def command_line(args: argparse.Namespace) -> list[str]:
    """The command as the report quotes it (the flags that change what runs)."""
    flags = [("--quick", args.quick), ("--max-trials", args.max_trials), ("--only", args.only), ("--cluster", args.cluster if args.cluster != "local" else None),
             ("--policy", args.policy if args.policy != "planner" else None), ("--strategist", args.strategist if args.strategist != "deterministic" else None),
             ("--models", args.models), ("--models-file", args.models_file), ("--llm-max-steps", args.llm_max_steps if args.llm_max_steps != 120 else None),
             ("--llm-record", args.llm_record), ("--llm-replay", args.llm_replay)]
    if args.policy == "llm" or args.strategist == "llm":
        flags += [("--llm-base-url", args.llm_base_url), ("--llm-model", args.llm_model), ("--llm-mode", args.llm_mode if args.llm_mode != "auto" else None)]
    out = ["reproduce", "--out", args.out]
    for flag, value in flags:
        if value is True:
            out.append(flag)
        elif value not in (None, False):
            out += [flag, str(value)]
    return out
