"""``labconsole bench NAME``: run a benchmark module from labconsole/benchmarks and print figures."""

from __future__ import annotations

import argparse
import ast
import importlib
import json
import pkgutil
import re
import sys
from pathlib import Path
from typing import Any

import labconsole.benchmarks as bench_pkg


def _modules() -> dict[str, Any]:
    """Every benchmark module, imported (for callers that want them all)."""
    return {name: importlib.import_module(mod) for name, (mod, _) in _catalogue().items()}


def _catalogue() -> dict[str, tuple[str, str]]:
    """NAME -> (module, HELP) of every benchmark, read from the modules' source, not imported.

    Importing them all costs about a second at every start of ``labconsole`` (DuckDB, asyncio,
    Textual's pieces...); a benchmark module loads only when its sub-command is used.
    """
    found = {}
    for info in pkgutil.iter_modules(bench_pkg.__path__):
        if info.name.startswith("_"):
            continue
        module = f"{bench_pkg.__name__}.{info.name}"
        consts, funcs = _top_level(Path(bench_pkg.__path__[0]) / f"{info.name}.py")
        if isinstance(consts.get("NAME"), str) and isinstance(consts.get("HELP"), str) and {"add_arguments", "run"} <= funcs:
            found[consts["NAME"]] = (module, consts["HELP"])
    return found


_ONE_LINE = re.compile(r'^(NAME|HELP) = ("[^"\\\n]*")$|^def (add_arguments|run)\(', re.M)


def _top_level(path: Path) -> tuple[dict[str, Any], set[str]]:
    """Constant assignments and function names at the top level of a module's source.

    Every start of ``labconsole`` reads these: one-line ``NAME = "..."`` / ``HELP = "..."`` and
    the two ``def`` lines are found by a line scan (parsing every benchmark's source cost ~45
    ms CPU a start); a module that states them otherwise is parsed.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return {}, set()
    consts: dict[str, Any] = {}
    funcs: set[str] = set()
    for m in _ONE_LINE.finditer(text):
        if m.group(1):
            consts[m.group(1)] = ast.literal_eval(m.group(2))
        else:
            funcs.add(m.group(3))
    if {"NAME", "HELP"} <= consts.keys() and {"add_arguments", "run"} <= funcs:
        return consts, funcs
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return {}, set()
    consts: dict[str, Any] = {}
    funcs: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            funcs.add(node.name)
        elif isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            try:
                consts[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return consts, funcs


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures (JSON with --json, else a table)", description="Benchmarks measure and print; they never assert.")
    sub = parser.add_subparsers(dest="bench", metavar="NAME")
    for name, (module, help_) in sorted(_catalogue().items()):
        _load_on_use(sub.add_parser(name, help=help_, description=help_), module)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _load_on_use(p: argparse.ArgumentParser, module_name: str) -> None:
    """Import the benchmark and add its arguments when argparse first parses its sub-command."""
    parse = p.parse_known_args

    def parse_known_args(args: Any = None, namespace: Any = None) -> Any:
        if not getattr(p, "_benchmark_loaded", False):
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            if not any(a.dest == "json" for a in p._actions):
                p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
            p.set_defaults(func=lambda a, m=module: _run(m, a))
            p._benchmark_loaded = True  # type: ignore[attr-defined]
        return parse(args, namespace)

    p.parse_known_args = parse_known_args  # type: ignore[method-assign]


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
