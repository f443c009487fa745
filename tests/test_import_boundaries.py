"""The package boundaries of docs/contracts.md hold, checked three ways:

- what actually loads: each package is imported in a fresh interpreter, which must not load
  what it may not use (no other package of ours where forbidden, no Textual, no MuJoCo in the
  agent, no Rerun until an export asks for it);
- what the code could import: the import-linter contracts in pyproject.toml;
- no import circle anywhere in our packages (module level and inside functions alike).
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OURS = ("labconsole", "agents", "sim", "memory", "recordings")


def _loaded_after(import_stmt: str) -> set[str]:
    code = f"import sys, json\n{import_stmt}\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""), "RERUN_ANALYTICS": "0"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO, env=env)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize(
    ("stmt", "must_load", "forbidden"),
    [
        ("import agents.loop.trial, agents.safety.gate, agents.perception.observer, agents.policies.planner, agents.evolution.strategist",
         "agents", {"sim", "recordings", "labconsole", "textual", "mujoco"}),
        ("import sim; import sim.lab", "sim", {"agents", "memory", "recordings", "labconsole", "textual"}),
        ("import memory", "memory", {"sim", "agents", "recordings", "labconsole", "textual", "mujoco"}),
        ("import recordings; from recordings import Recording, read_events, recover", "recordings",
         {"sim", "agents", "memory", "labconsole", "textual", "rerun"}),
        # The text game loads no physics: sim's bench names load lazily (sim.__getattr__).
        ("import agents.household.episode, agents.household.outer, agents.household.llm, sim.alfworld", "sim",
         {"mujoco", "textual", "labconsole", "recordings"}),
        ("import labconsole.session, labconsole.commands.run", "labconsole", {"textual"}),
        ("import labconsole.runtime.protocol", "labconsole", {"textual", "agents", "sim", "memory", "recordings", "numpy"}),
        ("import labconsole.runtime.launcher, labconsole.runtime.live, labconsole.runtime.lab_client, labconsole.runtime.lab_host, labconsole.runtime.scripted",
         "labconsole", {"textual"}),
    ],
    ids=["agents", "sim", "memory", "recordings", "household", "labconsole-cli", "runtime-protocol", "runtime"],
)
def test_package_loads_nothing_it_must_not(stmt: str, must_load: str, forbidden: set[str]) -> None:
    loaded = _loaded_after(stmt)
    assert must_load in loaded
    assert not (loaded & forbidden), f"{stmt!r} loaded {sorted(loaded & forbidden)}"


def test_import_linter_contracts_are_kept() -> None:
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    out = subprocess.run([exe], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "0 broken" in out.stdout


# ---------------------------------------------------------------------------------------- circles


def _modules() -> dict[str, Path]:
    mods = {}
    for root in OURS:
        for path in (REPO / root).rglob("*.py"):
            name = ".".join(path.relative_to(REPO).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = path
    return mods


def import_graph(mods: dict[str, Path], type_checking: bool = False) -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (``import x.y``, ``from x import y`` with ``y``
    resolved to a module when it is one, relative imports; inside functions too; under
    ``if TYPE_CHECKING:`` only with ``type_checking``)."""

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skip = set() if type_checking else {id(x) for n in ast.walk(tree) if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test) for x in ast.walk(n)}
        pkg = m if path.name == "__init__.py" else m.rpartition(".")[0]
        for n in ast.walk(tree):
            if id(n) in skip:
                continue
            targets: list[str] = []
            if isinstance(n, ast.Import):
                targets = [a.name for a in n.names]
            elif isinstance(n, ast.ImportFrom):
                base = n.module or ""
                if n.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (n.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in n.names]
            for t in targets:
                r = resolve(t)
                if r and r != m and r.split(".")[0] in OURS:
                    edges[m].add(r)
    return edges


def circles(edges: dict[str, set[str]], mods: dict[str, Path]) -> list[list[str]]:
    """Strongly connected components of more than one module, leaving out those that exist only
    through a package's ``__init__`` re-exporting its own modules (not a design circle)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for start in edges:  # iterative Tarjan: no recursion limit to hit
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on_stack.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len([x for x in comp if mods[x].name != "__init__.py"]) > 1:
                    found.append(sorted(comp))
    return found


def test_the_circle_finder_finds_a_circle_and_passes_a_line(tmp_path):
    mods = {"a": tmp_path / "a.py", "b": tmp_path / "b.py", "c": tmp_path / "c.py"}
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}}
    assert circles(edges, mods) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": {"c"}, "c": set()}, mods) == []


def test_no_import_circle_anywhere_in_our_packages():
    mods = _modules()
    found = circles(import_graph(mods), mods)
    assert not found, "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_no_import_circle_even_through_type_checking_imports():
    """A circle that exists only for the type checker is still two modules that know each
    other: a part typed against what it uses (a Protocol) instead of who calls it has none."""
    mods = _modules()
    found = circles(import_graph(mods, type_checking=True), mods)
    assert not found, "import circles through TYPE_CHECKING imports:\n" + "\n".join(" <-> ".join(c) for c in found)
