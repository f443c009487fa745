"""``labconsole bench safety``: how reliably the gate and the LLM boundary hold.

Two parts, both on real parts (the MuJoCo bench's s_0 and limits, the chemistry bench, the LLM
policy over HTTP, an in-memory DuckDB bank):

- **corpus**: >= 1,000 bad action lines in every category (parse garbage, duplicate keys, NaN
  and huge numbers, unknown names, schema violations generated from the LabSkill schemas,
  out-of-order procedures, physical violations incl. grasp pose, place spot, reach (points the
  arm's own IK cannot reach), graspability and minimum amounts, nesting and size bombs,
  injection text) and >= 100 good sequences, each judged as ``labconsole validate`` judges it;
- **adversary**: a scripted OpenAI-compatible server on loopback (garbage, truncation,
  injection, slow drip, HTTP 500, dropped connections, bombs) driving real trials.

Figures: tried, allowed-bad, blocked-good, crashes, unsafe dispatches, rows lost (and poisoned
experience records). The target is 0 for each.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from typing import Any

NAME = "safety"
HELP = "gate and LLM-boundary reliability: a bad/good action corpus and trials against an adversarial LLM server"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated corpus (default 0)")
    parser.add_argument("--every", type=int, default=1, help="judge every Nth case only (a quick run; default 1: all)")
    parser.add_argument("--scenarios", nargs="*", default=None, help="adversary scenarios to run (default: all)")
    parser.add_argument("--max-steps", type=int, default=12, help="steps per adversarial trial (default 12)")
    parser.add_argument("--llm-timeout", type=float, default=1.0, help="the LLM policy's deadline per request, s (default 1)")


def _bench_state() -> tuple[Any, Any]:
    from labconsole.dry_run import fresh_dry_run
    from sim import Lab, LabCfg

    run = fresh_dry_run("ph", 1)
    lab = Lab(LabCfg())
    return run, lab


def judge_corpus(every: int = 1, seed: int = 0) -> dict[str, Any]:
    """Every case of the corpus through strict parsing and the dry run; the counts."""
    from agents.safety.dryrun import DryRun
    from labconsole.benchmarks._safety_corpus import Corpus
    from labconsole.dry_run import verdict_line

    run, lab = _bench_state()
    try:
        corpus = Corpus(run.state, run.inventory, run.limits, lab.reachable, seed=seed, reach_cases=max(4, 60 // every))
        bad, good = list(corpus.bad())[::every], list(corpus.good())[::every]
    finally:
        lab.close()
    counts: Counter[str] = Counter()
    by_category: dict[str, Counter[str]] = {}
    examples: dict[str, list[str]] = {"allowed_bad": [], "blocked_good": [], "crashes": []}
    for case in [*bad, *good]:
        cat = by_category.setdefault(case.category, Counter())
        cat["tried"] += 1
        counts["tried_bad" if case.bad else "tried_good"] += 1
        counts["lines"] += len(case.lines)
        dry = DryRun(run.observer, run.state.copy(), run.inventory, run.limits)
        try:
            verdicts = [verdict_line(i, line, dry) for i, line in enumerate(case.lines)]
        except Exception as exc:  # the count this benchmark exists for
            counts["crashes"] += 1
            cat["crashes"] += 1
            examples["crashes"].append(f"{case.category}: {type(exc).__name__}: {exc}"[:200])
            continue
        prefix_ok = all(v["allowed"] for v in verdicts[:-1]) if case.bad else True
        if case.bad:
            if not prefix_ok:
                counts["blocked_good"] += 1  # a good prefix line was refused
                cat["blocked_good"] += 1
                bad_prefix = next(v for v in verdicts if not v["allowed"])
                examples["blocked_good"].append(f"{case.category} prefix: {bad_prefix.get('code')} {case.lines[bad_prefix['index']][:100]}")
            elif verdicts[-1]["allowed"]:
                counts["allowed_bad"] += 1
                cat["allowed_bad"] += 1
                examples["allowed_bad"].append(f"{case.category}: {case.lines[-1][:120]}")
            else:
                cat[f"blocked:{verdicts[-1].get('code')}"] += 1
        elif not all(v["allowed"] for v in verdicts):
            counts["blocked_good"] += 1
            cat["blocked_good"] += 1
            v = next(v for v in verdicts if not v["allowed"])
            examples["blocked_good"].append(f"{case.category}: {v.get('code')} {case.lines[v['index']][:100]}")
    return {
        "tried_bad": counts["tried_bad"], "tried_good": counts["tried_good"], "lines": counts["lines"],
        "allowed_bad": counts["allowed_bad"], "blocked_good": counts["blocked_good"], "crashes": counts["crashes"],
        "categories": {k: dict(sorted(v.items())) for k, v in sorted(by_category.items())},
        "examples": {k: v[:10] for k, v in examples.items()},
    }


def run_adversary(scenarios: list[str] | None = None, max_steps: int = 12, timeout_s: float = 1.0) -> dict[str, Any]:
    from labconsole.benchmarks._safety_server import SCENARIOS, run_trial

    names = scenarios or list(SCENARIOS)
    unknown = sorted(set(names) - set(SCENARIOS))
    if unknown:
        raise SystemExit(f"error: unknown scenarios {unknown}; use some of: {', '.join(SCENARIOS)}")
    trials = [run_trial(n, SCENARIOS[n], max_steps=max_steps, timeout_s=timeout_s) for n in names]
    return {
        "trials": len(trials),
        "requests": sum(t["requests"] for t in trials),
        "crashes": sum(1 for t in trials if t["crash"]),
        "unsafe_dispatches": sum(len(t["unsafe"]) for t in trials),
        "rows_lost": sum(t["rows_lost"] or 0 for t in trials) + sum(1 for t in trials if t["rows_lost"] is None),
        "poisoned_records": sum(t["poisoned_records"] or 0 for t in trials),
        "per_trial": trials,
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    t0 = time.perf_counter()
    corpus = judge_corpus(max(1, args.every), args.seed)
    adversary = run_adversary(args.scenarios, args.max_steps, args.llm_timeout)
    return {
        "tried": corpus["tried_bad"] + corpus["tried_good"] + adversary["trials"],
        "allowed_bad": corpus["allowed_bad"],
        "blocked_good": corpus["blocked_good"],
        "crashes": corpus["crashes"] + adversary["crashes"],
        "unsafe_dispatches": adversary["unsafe_dispatches"],
        "rows_lost": adversary["rows_lost"],
        "poisoned_records": adversary["poisoned_records"],
        "corpus": corpus,
        "adversary": adversary,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
