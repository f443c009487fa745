"""The reproduction's 500-trial mixed memory stream, one bank variant per process.

`labconsole reproduce --only memory` runs the three bank variants (forgetting, no forgetting,
store-all) as executor units. This script runs the same `stream_memory` for one variant in its
own process, so the three can run side by side on any machine without Ray, each appending its
rows to ``DIR/rows-VARIANT.jsonl`` as it goes (a stopped run keeps every finished trial).
``--collect DIR`` then writes ``DIR/results.json`` in the reproduce format, which
``labconsole reproduce --merge`` folds into a report beside the other experiments.

    python scripts/memory_stream.py forgetting runs/memory &
    python scripts/memory_stream.py no_forgetting runs/memory &
    python scripts/memory_stream.py store_all runs/memory &
    python scripts/memory_stream.py --collect runs/memory
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

VARIANTS = ("forgetting", "no_forgetting", "store_all")


def run(variant: str, out: Path, trials: int | None) -> int:
    from labconsole.experiments import reproduce as R

    out.mkdir(parents=True, exist_ok=True)
    rows = out / f"rows-{variant}.jsonl"
    if rows.exists():
        print(f"{rows} exists: this script does not resume a stream (its bank would be ahead of its rows); "
              "move it away or use another folder", file=sys.stderr)
        return 2
    cfg = R.ReproduceConfig(out=str(out), quick=False, only=("memory",), max_trials=trials)
    (out / f"meta-{variant}.json").write_text(json.dumps({"commit": R.commit(), "trials": trials}))
    with rows.open("w") as f:
        for n, row in R.stream_memory(out / "work", cfg.to_dict(), variant):
            f.write(json.dumps(row, default=str) + "\n")
            f.flush()
            print(f"{variant} #{n + 1} {row['task']} success={row['success']} memory={row['memory_size']}", flush=True)
    return 0


def collect(out: Path) -> int:
    from labconsole.experiments import report

    rows = [json.loads(line) for v in VARIANTS if (out / f"rows-{v}.jsonl").exists()
            for line in (out / f"rows-{v}.jsonl").read_text().splitlines() if line.strip()]
    if not rows:
        print(f"no rows-*.jsonl in {out}", file=sys.stderr)
        return 2
    metas = [json.loads(p.read_text()) for p in sorted(out.glob("meta-*.json"))]
    head = ", ".join(dict.fromkeys(m.get("commit", "unknown") for m in metas)) or "unknown"
    doc = {"config": {"only": ["memory"], "quick": False, "lab_id": "lab-1", "profile_seed": 0}, "commit": head, "cluster": "one process per bank variant", "wall_s": None,
           "failed_units": [], "summary": report.summarise(rows), "rows": rows,
           "command": "python scripts/memory_stream.py VARIANT DIR (x3) && python scripts/memory_stream.py --collect DIR"}
    (out / "results.json").write_text(json.dumps(doc, indent=1, default=str))
    print(json.dumps(doc["summary"].get("memory", {}), indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("variant", nargs="?", choices=VARIANTS, help="bank variant to run")
    p.add_argument("out", type=Path, nargs="?", help="folder for rows-VARIANT.jsonl and the banks")
    p.add_argument("--trials", type=int, default=None, help="stop after this many trials (default: the full 500)")
    p.add_argument("--collect", type=Path, metavar="DIR", help="write DIR/results.json from the variants' rows")
    a = p.parse_args(argv)
    if a.collect:
        return collect(a.collect)
    if a.variant is None or a.out is None:
        p.error("give a variant and a folder, or --collect DIR")
    return run(a.variant, a.out, a.trials)


if __name__ == "__main__":
    raise SystemExit(main())
