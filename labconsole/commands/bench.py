"""``labconsole bench NAME``: run a benchmark module from labconsole/benchmarks and print figures."""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from typing import Any

import labconsole.benchmarks as bench_pkg


def _modules() -> dict[str, Any]:
    found = {}
    for info in pkgutil.iter_modules(bench_pkg.__path__):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{bench_pkg.__name__}.{info.name}")
        if all(hasattr(module, a) for a in ("NAME", "HELP", "add_arguments", "run")):
            found[module.NAME] = module
    return found


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures (JSON with --json, else a table)", description="Benchmarks measure and print; they never assert.")
    sub = parser.add_subparsers(dest="bench", metavar="NAME")
    for name, module in sorted(_modules().items()):
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        if not any(a.dest == "json" for a in p._actions):
            p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
        p.set_defaults(func=lambda args, m=module: _run(m, args))
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _run(module: Any, args: argparse.Namespace) -> int:
    figures = module.run(args)
    if getattr(args, "json", False):
        print(json.dumps(figures, indent=2, default=str))
    else:
        print(format_table(figures))
    return 0


def format_table(figures: dict[str, Any], indent: str = "") -> str:
    """A readable two-column table of (nested) figures."""
    lines = []
    width = max((len(str(k)) for k in figures), default=0)
    for key, value in figures.items():
        if isinstance(value, dict):
            lines.append(f"{indent}{key}:")
            lines.append(format_table(value, indent + "  "))
        elif isinstance(value, float):
            lines.append(f"{indent}{str(key).ljust(width)}  {value:.4g}")
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            lines.append(f"{indent}{key}:")
            cols = list(value[0])
            lines.append(indent + "  " + "  ".join(c.rjust(10) for c in cols))
            for row in value:
                lines.append(indent + "  " + "  ".join((f"{row.get(c):.4g}" if isinstance(row.get(c), float) else str(row.get(c))).rjust(10) for c in cols))
        else:
            lines.append(f"{indent}{str(key).ljust(width)}  {value}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
