"""Cassettes: every request a run sends a model and every reply, recorded once, replayed exactly.

In the manner of VCR.py: a cassette file holds what an OpenAI-compatible endpoint was sent and
what it answered, so a model's trial (a continual stream, a whole reproduction) re-runs offline,
bit for bit, without paying for the model again. ``ChatClient`` records into a cassette, or
replays from one instead of opening any connection.

- **What is matched** (``MATCH_ON``): what the model sees and how it samples: the model name, the
  messages, the tool definitions and tool choice, the response format, ``max_tokens``,
  ``temperature`` and ``seed``. The base URL and the key are not (a key is never recorded; the
  key travels in a header, the cassette keeps request bodies only).
- **Order**: requests replay in the order they were recorded, per track. A track is one client's
  sequence (a trial, a continual stream, one unit of a reproduction); a run that keeps several
  streams apart records one track per stream.
- **A difference stops the run**: a replayed request that is not the recorded one raises
  ``CassetteMismatch`` naming the track, the request's number and the first field that differs
  (``messages[1].content``, character 212: recorded '...', sent '...'), never a new answer. A
  replay that runs out of recorded requests stops the same way; one that leaves recorded
  requests unasked is reported by ``Cassette.check_played``.
- **An attempt is what the transport saw**: each request keeps all its HTTP attempts (status
  and body text, or the timeout or transport error), with their latency, so a replay takes the
  same retries, reports the same costs and fails where the recorded run failed.

A cassette from someone else is untrusted input: its shape is checked when it is opened
(``CassetteError``), and the reply bodies it holds go through the client's bounded parser like
any reply from the network.

File format (JSON, ``FORMAT``/``VERSION``)::

    {"format": "labevolver.llm-cassette", "version": 1, "match_on": [...],
     "tracks": {"trial": [{"request": {...}, "endpoint": "http://...",
                           "attempts": [{"status": 200, "body": "...", "latency_s": 1.2}]}]}}
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

FORMAT = "labevolver.llm-cassette"
VERSION = 1
#: The request fields a replayed request must agree on with the recorded one.
MATCH_ON = ("model", "messages", "tools", "tool_choice", "response_format", "max_tokens", "temperature", "seed")
#: A cassette file larger than this is refused unread (a quick pH row is a few MB).
MAX_CASSETTE_BYTES = 512 * 1024 * 1024
#: Characters of each side a mismatch message quotes around the first differing character.
QUOTE_CHARS = 60


class CassetteError(Exception):
    """A cassette that cannot be used (missing, unreadable, not a cassette); the message says why."""


class CassetteMismatch(CassetteError):
    """A replayed request differs from the recorded one, or asks for more than was recorded.

    ``track``, ``index`` (0-based request number in the track) and ``where`` (the first field
    that differs, e.g. ``messages[1].content``; None when the track ran out) say where.
    """

    def __init__(self, message: str, *, track: str, index: int, where: str | None):
        super().__init__(message)
        self.track, self.index, self.where = track, index, where


@dataclass(frozen=True)
class Attempt:
    """One HTTP attempt of a request: the status and body text, or the client's error."""

    latency_s: float
    status: int | None = None
    body: str | None = None
    #: An error the client raised instead of reading a reply: code (``llm.timeout``,
    #: ``llm.transport``, ``llm.bad_response``) and message.
    error_code: str | None = None
    error_message: str | None = None

    def to_dict(self) -> dict[str, Any]:
        if self.error_code is not None:
            return {"error": {"code": self.error_code, "message": self.error_message or ""}, "latency_s": round(self.latency_s, 6)}
        return {"status": self.status, "body": self.body, "latency_s": round(self.latency_s, 6)}

    @classmethod
    def from_dict(cls, d: Any, where: str) -> "Attempt":
        if not isinstance(d, dict):
            raise CassetteError(f"{where} is not an object")
        latency = d.get("latency_s", 0.0)
        if not isinstance(latency, (int, float)) or isinstance(latency, bool) or not latency >= 0:
            raise CassetteError(f"{where}.latency_s is not a non-negative number")
        if "error" in d:
            err = d["error"]
            if not isinstance(err, dict) or not isinstance(err.get("code"), str) or not isinstance(err.get("message", ""), str):
                raise CassetteError(f"{where}.error must be {{\"code\": str, \"message\": str}}")
            return cls(float(latency), error_code=err["code"], error_message=err.get("message", ""))
        status, body = d.get("status"), d.get("body")
        if not isinstance(status, int) or isinstance(status, bool) or not isinstance(body, str):
            raise CassetteError(f"{where} needs an integer 'status' and a string 'body' (or an 'error')")
        return cls(float(latency), status=status, body=body)


@dataclass
class Interaction:
    """One request (its body as sent) and every attempt the client made for it."""

    request: dict[str, Any]
    attempts: list[Attempt]
    endpoint: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"request": self.request, "endpoint": self.endpoint, "attempts": [a.to_dict() for a in self.attempts]}


def matched(request: dict[str, Any]) -> dict[str, Any]:
    """The part of a request body a replay must agree on (``MATCH_ON``; absent fields are None)."""
    return {k: request.get(k) for k in MATCH_ON}


def _quote(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, default=str)


def first_difference(recorded: Any, sent: Any, path: str = "") -> tuple[str, str] | None:
    """Where two JSON-like values first differ, and how: (path, description); None if equal.

    Walks objects key by key (in the recorded order, then keys only the sent one has) and lists
    element by element; two strings are compared character by character.
    """
    if type(recorded) is not type(sent) and not (isinstance(recorded, (int, float)) and isinstance(sent, (int, float)) and not isinstance(recorded, bool) and not isinstance(sent, bool)):
        return path or "(request)", f"recorded {_quote(recorded)[:QUOTE_CHARS * 2]}, sent {_quote(sent)[:QUOTE_CHARS * 2]}"
    if isinstance(recorded, dict):
        for k in list(recorded) + [k for k in sent if k not in recorded]:
            sub = f"{path}.{k}" if path else str(k)
            if k not in sent:
                return sub, "recorded, but missing from the sent request"
            if k not in recorded:
                return sub, f"sent ({_quote(sent[k])[:QUOTE_CHARS]}), but not in the recorded request"
            found = first_difference(recorded[k], sent[k], sub)
            if found is not None:
                return found
        return None
    if isinstance(recorded, list):
        for i, (a, b) in enumerate(zip(recorded, sent)):
            found = first_difference(a, b, f"{path}[{i}]")
            if found is not None:
                return found
        if len(recorded) != len(sent):
            return path, f"recorded {len(recorded)} items, sent {len(sent)}"
        return None
    if isinstance(recorded, str):
        if recorded == sent:
            return None
        i = next((j for j, (a, b) in enumerate(zip(recorded, sent)) if a != b), min(len(recorded), len(sent)))
        lo = max(0, i - QUOTE_CHARS // 2)
        return path, (f"character {i}: recorded {_quote(recorded[lo:i + QUOTE_CHARS])}, sent {_quote(sent[lo:i + QUOTE_CHARS])}")
    if recorded != sent:
        return path, f"recorded {_quote(recorded)}, sent {_quote(sent)}"
    return None


class Track:
    """One client's requests, in order: recorded into, or replayed from.

    Thread-safe (one lock): a trial's policy and its Strategist may share a track.
    """

    def __init__(self, name: str, mode: str, interactions: list[Interaction] | None = None):
        if mode not in ("record", "replay"):
            raise ValueError(f"unknown cassette mode {mode!r}; use record or replay")
        self.name, self.mode = name, mode
        self.interactions: list[Interaction] = list(interactions or [])
        self.played = 0
        self._lock = threading.Lock()

    @property
    def replaying(self) -> bool:
        return self.mode == "replay"

    def record(self, request: dict[str, Any], attempts: list[Attempt], endpoint: str = "") -> None:
        """Append one request and its attempts (record mode)."""
        if self.replaying:
            raise CassetteError(f"track {self.name!r} is being replayed; nothing is recorded into it")
        with self._lock:
            self.interactions.append(Interaction(json.loads(json.dumps(request)), list(attempts), endpoint))

    def play(self, request: dict[str, Any]) -> list[Attempt]:
        """The recorded attempts of the next request, if ``request`` is the recorded one.

        Raises:
            CassetteMismatch: the request differs from the recorded one (the first difference is
                named), or the track has no more recorded requests.
        """
        with self._lock:
            index = self.played
            if index >= len(self.interactions):
                raise CassetteMismatch(
                    f"cassette track {self.name!r} has {len(self.interactions)} recorded requests and the replayed run sent "
                    f"request {index + 1}: the run has diverged from the recording (a different lab, seed, method, bank "
                    f"or code), so there is no recorded answer; record the run again with --llm-record",
                    track=self.name, index=index, where=None)
            recorded = self.interactions[index]
            found = first_difference(matched(recorded.request), matched(json.loads(json.dumps(request))))
            if found is not None:
                where, how = found
                raise CassetteMismatch(
                    f"cassette track {self.name!r}, request {index + 1}: the replayed request differs from the recorded one at "
                    f"{where}: {how}. A replay never asks the model anew; record the run again with --llm-record, or replay "
                    f"it with the settings it was recorded with", track=self.name, index=index, where=where)
            self.played += 1
            return list(recorded.attempts)

    def unplayed(self) -> int:
        """Recorded requests a replay has not asked for (yet)."""
        return len(self.interactions) - self.played if self.replaying else 0


@dataclass
class Cassette:
    """A cassette file: tracks by name, in record or replay mode.

    Use ``Cassette.record(path)`` / ``Cassette.replay(path)``; ``track(name)`` hands a client its
    track (one is created in record mode; in replay mode it must exist), ``save()`` writes a
    recording (atomically: a temporary file renamed over the target).
    """

    path: Path
    mode: str
    tracks: dict[str, Track] = field(default_factory=dict)

    @classmethod
    def record(cls, path: str | Path, *, replace: bool = False) -> "Cassette":
        """A new cassette to record into; an existing file is kept unless ``replace``.

        Raises:
            CassetteError: the file exists (and not ``replace``), or its folder cannot be made.
        """
        p = Path(path)
        if p.exists() and not replace:
            raise CassetteError(f"{p} exists; a cassette is never replaced silently: give another file, or delete it first")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CassetteError(f"cannot create the folder of {p}: {exc}") from None
        return cls(p, "record")

    @classmethod
    def replay(cls, path: str | Path) -> "Cassette":
        """A recorded cassette to replay from.

        Raises:
            CassetteError: missing, unreadable, too large, not JSON or not a cassette of this
                format (the message names what is wrong).
        """
        p = Path(path)
        try:
            size = p.stat().st_size
        except OSError as exc:
            raise CassetteError(f"cannot open the cassette {p}: {exc.strerror or exc}") from None
        if size > MAX_CASSETTE_BYTES:
            raise CassetteError(f"{p} is {size} bytes, more than a cassette may be ({MAX_CASSETTE_BYTES}); refused unread")
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
            raise CassetteError(f"{p} is not a readable JSON cassette: {str(exc)[:200]}") from None
        return cls(p, "replay", parse_tracks(doc, str(p)))

    def track(self, name: str) -> Track:
        """The track called ``name`` (created when recording).

        Raises:
            CassetteError: replaying, and the cassette has no such track (the message lists them).
        """
        existing = self.tracks.get(name)
        if existing is not None:
            return existing
        if self.mode == "replay":
            known = ", ".join(sorted(self.tracks)) or "none"
            raise CassetteError(f"the cassette {self.path} has no track {name!r} (it has: {known}); it was recorded from another "
                                f"run (a different command, experiment or set of models)")
        self.tracks[name] = Track(name, "record")
        return self.tracks[name]

    def add_tracks(self, tracks: Iterable[Track]) -> None:
        """Take over tracks recorded elsewhere (e.g. by the units of a reproduction)."""
        for t in tracks:
            if t.name in self.tracks:
                raise CassetteError(f"track {t.name!r} was recorded twice")
            self.tracks[t.name] = Track(t.name, "record", t.interactions)

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "match_on": list(MATCH_ON),
                "tracks": {name: [i.to_dict() for i in t.interactions] for name, t in sorted(self.tracks.items())}}

    def save(self) -> Path:
        """Write the recorded tracks to ``path`` (record mode); returns the path."""
        if self.mode != "record":
            raise CassetteError(f"{self.path} was opened for replay; it is never written")
        save_tracks(self.path, self.tracks.values())
        return self.path

    def check_played(self) -> None:
        """Raise ``CassetteMismatch`` if a replay left recorded requests unasked (it diverged)."""
        for t in self.tracks.values():
            if t.unplayed():
                raise CassetteMismatch(
                    f"cassette track {t.name!r}: the replay asked {t.played} of {len(t.interactions)} recorded requests and ended; "
                    f"the run diverged from the recording", track=t.name, index=t.played, where=None)

    def requests(self) -> int:
        return sum(len(t.interactions) for t in self.tracks.values())


def save_tracks(path: Path, tracks: Iterable[Track]) -> None:
    """Write ``tracks`` as one cassette file at ``path`` (a temporary file renamed over it)."""
    doc = {"format": FORMAT, "version": VERSION, "match_on": list(MATCH_ON),
           "tracks": {t.name: [i.to_dict() for i in t.interactions] for t in sorted(tracks, key=lambda t: t.name)}}
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, ensure_ascii=False, separators=(",", ":")), encoding="utf-8")
    os.replace(tmp, path)


def parse_tracks(doc: Any, where: str) -> dict[str, Track]:
    """The replay tracks of a decoded cassette document; ``CassetteError`` on any bad shape."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CassetteError(f"{where} is not a cassette (no \"format\": \"{FORMAT}\")")
    if doc.get("version") != VERSION:
        raise CassetteError(f"{where} is cassette version {doc.get('version')!r}; this program reads version {VERSION}")
    tracks = doc.get("tracks")
    if not isinstance(tracks, dict):
        raise CassetteError(f"{where} has no 'tracks' object")
    out: dict[str, Track] = {}
    for name, items in tracks.items():
        if not isinstance(items, list):
            raise CassetteError(f"{where}: track {name!r} is not a list of requests")
        interactions = []
        for i, item in enumerate(items):
            at = f"{where}: track {name!r} request {i + 1}"
            if not isinstance(item, dict) or not isinstance(item.get("request"), dict) or not isinstance(item.get("attempts"), list) or not item["attempts"]:
                raise CassetteError(f"{at} needs a 'request' object and a non-empty 'attempts' list")
            attempts = [Attempt.from_dict(a, f"{at} attempt {j + 1}") for j, a in enumerate(item["attempts"])]
            interactions.append(Interaction(item["request"], attempts, str(item.get("endpoint", ""))[:500]))
        out[str(name)] = Track(str(name), "replay", interactions)
    return out


def load_track_file(path: Path) -> list[Track]:
    """The tracks of a cassette file written by ``save_tracks``, to merge them (as recorded)."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    return [Track(t.name, "record", t.interactions) for t in parse_tracks(doc, str(path)).values()]
