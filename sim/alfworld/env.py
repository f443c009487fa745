"""The ALFWorld text world behind the player's view: observation text, inferred inventory,
admissible commands, and whether the task is won.

It wraps ``textworld.start`` with alfworld's ``AlfredDemangler`` and ``AlfredInfos`` (the
recipe of the games' README) and requests from the engine only what a player sees: the
``won`` flag and the admissible commands. The game's PDDL facts, its walkthrough and the
policy commands are never requested, and games are named by opaque ids, because the path of a
game file spells out the task type and the objects (``pick_heat_then_place_in_recep-Egg-...``).
"""

from __future__ import annotations

import gzip
import hashlib
import os
import pickle
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from sim.alfworld.data import data_root, game_files

_PICK = re.compile(r"You pick up the (?P<obj>[\w\s]+? \d+) from the ")
_LEAVE = re.compile(r"You (?:move|put) the (?P<obj>[\w\s]+? \d+) (?:to|in|on) the ")


@dataclass(frozen=True)
class TextStep:
    """What the player perceives after a reset or a command."""

    text: str
    admissible: tuple[str, ...]
    inventory: tuple[str, ...]
    won: bool
    done: bool


def game_id(path: Path) -> str:
    """Opaque, stable id of a game file (its relative path hashed): reveals nothing of the task."""
    parts = path.parts[-4:]  # split/task/trial/game.tw-pddl
    return "g-" + hashlib.sha1("/".join(parts).encode()).hexdigest()[:12]


class AlfworldCatalogue:
    """The games of one split, by opaque id, in a stable order."""

    def __init__(self, split: str, root: Path | None = None):
        self.split = split
        self._paths = {game_id(p): p for p in game_files(split, root)}

    def ids(self) -> list[str]:
        return list(self._paths)

    def __len__(self) -> int:
        return len(self._paths)

    def path_of(self, gid: str) -> Path:
        """The game file of `gid` (for the world only; never handed to the agent)."""
        try:
            return self._paths[gid]
        except KeyError:
            raise KeyError(f"no game {gid!r} in split {self.split}") from None


def _translate_once() -> None:
    """Translate each game's PDDL to SAS once instead of four times per reset.

    textworld builds its PDDL state in ``load`` and again in ``reset``, and each build
    translates the problem twice (once "optimized" for replanning, which only serves
    walkthroughs and policy commands: never requested here). The translation is a pure function
    of (domain, problem), so the latest one is reused; a reset drops from ~4 s to ~1 s.
    """
    import fast_downward

    if getattr(fast_downward.pddl2sas, "_labevolver_cached", False):
        return
    original = fast_downward.pddl2sas
    last: dict[tuple[str, str], object] = {}

    def pddl2sas(domain: str, problem: str, verbose: bool = False, optimize: bool = False):  # noqa: ANN202
        key = (domain, problem)
        if key not in last:
            last.clear()
            last[key] = _sas_from_disk(domain, problem) or _sas_to_disk(domain, problem, original(domain, problem, verbose=verbose))
        return last[key]

    pddl2sas._labevolver_cached = True  # type: ignore[attr-defined]
    fast_downward.pddl2sas = pddl2sas


def _textgen_once() -> None:
    """Parse each grammar string and query once instead of at every step (same text out).

    textworld writes every observation by deriving the game's text grammar, and each derivation
    re-parses the same rule strings with tatsu (``_parse_and_convert``) and the same conditions
    (``Rule.parse_conjunctive_query``), and deep-copies the game state with every symbol it
    copies (``Symbol.copy`` copies the whole context, then replaces it). All three are pure
    functions of their text or discard what they copy, so: parses are cached (each caller gets
    a fresh copy of the parsed symbols, which it mutates), queries are cached (rules are only
    read), and a copied symbol shares the state, facts and entity infos that its new context
    shares anyway. A step drops from ~0.6 s to well under that; the words are unchanged (a
    test plays games with and without this and compares every observation).
    """
    from copy import deepcopy

    from textworld.envs.pddl import textgen
    from textworld.logic import Rule

    if getattr(textgen, "_labevolver_cached", False):
        return
    parse_original = textgen._parse_and_convert
    parsed: dict[tuple[object, ...], object] = {}

    def parse_and_convert(*args, **kwargs):  # noqa: ANN202
        key = (args, tuple(sorted(kwargs.items())))
        if key not in parsed:
            parsed[key] = parse_original(*args, **kwargs)
        return deepcopy(parsed[key])

    query_original = Rule.parse_conjunctive_query.__func__  # type: ignore[attr-defined]
    queries: dict[str, object] = {}

    def parse_conjunctive_query(cls, expr: str):  # noqa: ANN202, ANN001
        if expr not in queries:
            queries[expr] = query_original(cls, expr)
        return queries[expr]

    def symbol_copy(self, context):  # noqa: ANN202, ANN001
        shared = [self.context.get(k) for k in ("state", "facts", "entity_infos")] if self.context else []
        memo = {id(obj): obj for obj in shared if obj is not None}
        out = deepcopy(self, memo)
        out.context = textgen.copy_context(context)
        return out

    def copy_context(context):  # noqa: ANN202, ANN001
        # The original deep-copies the variables (entity infos) and the mapping (logic
        # variables); derivations only add keys to these dicts, never change their values.
        return {"state": context["state"], "facts": context["facts"], "variables": dict(context["variables"]),
                "mapping": dict(context["mapping"]), "entity_infos": context["entity_infos"]}

    textgen._parse_and_convert = parse_and_convert
    textgen.copy_context = copy_context
    Rule.parse_conjunctive_query = classmethod(parse_conjunctive_query)  # type: ignore[method-assign]
    textgen.Symbol.copy = symbol_copy
    textgen._labevolver_cached = True


def _sas_path(domain: str, problem: str) -> Path | None:
    """Where the translation of (domain, problem) is kept between runs (None: not kept).

    ``LABEVOLVER_ALFWORLD_SAS_CACHE`` names the folder ("0": keep nothing); by default it is
    beside the unpacked games' cache. Keyed by the hash of both texts, so a changed game or
    domain is translated afresh.
    """
    folder = os.environ.get("LABEVOLVER_ALFWORLD_SAS_CACHE", str(Path.home() / ".cache" / "labevolver" / "alfworld-sas"))
    if folder == "0":
        return None
    digest = hashlib.sha256(domain.encode() + b"\0" + problem.encode()).hexdigest()
    return Path(folder) / f"{digest}.pkl.gz"


def _sas_from_disk(domain: str, problem: str) -> object | None:
    path = _sas_path(domain, problem)
    if path is None or not path.exists():
        return None
    try:
        return pickle.loads(gzip.decompress(path.read_bytes()))  # our own file: (task, sas text)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError):
        return None  # a torn or foreign file: translate again


def _sas_to_disk(domain: str, problem: str, sas: object) -> object:
    path = _sas_path(domain, problem)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(gzip.compress(pickle.dumps(sas), compresslevel=3))
            tmp.replace(path)  # atomic: two streams of the same games may write it at once
        except OSError:
            pass  # a read-only home only costs the translation next time
    return sas


class AlfworldWorld:
    """One text world at a time: ``reset(game_id)`` loads a game, ``step(command)`` plays it.

    Args:
        catalogue: the split's games.
        max_steps: the engine ends the episode after this many commands (None: no cap here;
            Success@20 is counted by the caller).
    """

    def __init__(self, catalogue: AlfworldCatalogue, max_steps: int | None = None):
        self._catalogue = catalogue
        self._env = None
        self._inventory: list[str] = []
        self._max_steps = max_steps
        self._steps = 0

    @property
    def split(self) -> str:
        return self._catalogue.split

    def game_ids(self) -> list[str]:
        return self._catalogue.ids()

    def reset(self, gid: str) -> TextStep:
        import textworld
        import textworld.gym  # noqa: F401  (registers the wrappers' dependencies)
        from alfworld.agents.environment.alfred_tw_env import AlfredDemangler, AlfredInfos

        self.close()
        _translate_once()
        if os.environ.get("LABEVOLVER_ALFWORLD_TEXTGEN_CACHE", "1") != "0":  # "0": textworld as shipped (the test compares)
            _textgen_once()
        infos = textworld.EnvInfos(won=True, admissible_commands=True)
        self._env = textworld.start(str(self._catalogue.path_of(gid)), request_infos=infos,
                                    wrappers=[AlfredDemangler(shuffle=False), AlfredInfos])
        state = self._env.reset()
        self._inventory = []
        self._steps = 0
        return self._view(state, done=False)

    def step(self, command: str) -> TextStep:
        if self._env is None:
            raise RuntimeError("no game loaded: call reset(game_id) first")
        state, _score, done = self._env.step(command)
        self._steps += 1
        text = str(state.feedback or "")
        if (m := _PICK.search(text)) and m.group("obj") not in self._inventory:
            self._inventory.append(m.group("obj"))
        elif m := _LEAVE.search(text):
            self._inventory = [o for o in self._inventory if o != m.group("obj")]
        if self._max_steps is not None and self._steps >= self._max_steps:
            done = True
        return self._view(state, done=bool(done))

    def _view(self, state: object, done: bool) -> TextStep:
        text = str(getattr(state, "feedback", "") or "")
        adm = tuple(getattr(state, "admissible_commands", None) or ())
        won = bool(getattr(state, "won", False))
        return TextStep(text=text.strip(), admissible=adm, inventory=tuple(self._inventory), won=won, done=done or won)

    def close(self) -> None:
        if self._env is not None:
            try:
                self._env.close()
            finally:
                self._env = None


def open_world(split: str, root: Path | None = None) -> AlfworldWorld:
    """The world for `split` over the unpacked games (see `sim.alfworld.data`)."""
    return AlfworldWorld(AlfworldCatalogue(split, root or data_root()))


__all__: Sequence[str] = ("TextStep", "AlfworldWorld", "AlfworldCatalogue", "open_world", "game_id")
