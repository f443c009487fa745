"""The LLM Strategist: deterministic payloads, texts written by a language model.

Payloads always come from the deterministic fit (the planner computes with them); only the
texts a person or an LLM policy reads are rewritten, through an OpenAI-compatible chat
endpoint (the LLM policy's ``ChatClient``, so the request is costed, on the trial's stream as an
``llm`` event, and in the cassette when one records or replays).

The model's reply is untrusted like any other before anything reaches the bank
(``checked_texts``): parsed strictly (``agents.policies.wire``: one JSON object, no duplicate
keys, no NaN, bounded depth) into exactly ``{"texts": [one string per record]}`` and nothing
else; each text flattened to one printable line and cut at ``TEXT_CHARS``
(``agents.safety.sanitize.summary``); and a text that states a number the record does not hold
(a hallucinated dose, a wrong strength) is refused. A refused text, or any failure of the
request, keeps that record's deterministic text: extraction never loses a trial's experience.
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable

from agents.evolution.strategist import Strategist
from agents.goals import Goal
from agents.loop.trajectory import Trajectory
from agents.policies.cassette import Track
from agents.policies.llm_client import ChatClient, LLMError
from agents.policies.llm_costs import llm_event
from agents.policies.wire import WireError, json_object_text, loads_strict
from agents.safety.sanitize import summary
from memory import Experience

log = logging.getLogger(__name__)

#: Longest experience text kept from the model (the prompt quotes at most 300 characters).
TEXT_CHARS = 240
#: Payload keys the model is not shown: a clock reading means nothing to a writer, and would make
#: every replayed request differ from the recorded one.
UNSHOWN = frozenset({"_noted_at"})
_NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?![\w])")


@dataclass
class LLMStrategist(Strategist):
    """Deterministic payloads, texts written by a language model (OpenAI-compatible endpoint).

    One chat request per trial: the records as JSON in, ``{"texts": [...]}`` out, one short
    sentence per record, each checked (``checked_texts``) before it replaces the deterministic
    text. A failed request keeps every deterministic text and logs a warning.
    """

    base_url: str = "http://127.0.0.1:8080/v1"
    model: str = "default"
    api_key: str = ""
    timeout_s: float = 60.0
    max_tokens: int = 512
    #: A cassette track to record the request into, or to replay it from.
    cassette: Track | None = None
    #: A ready client (tests pass one with a mock transport); None: one per request.
    client: ChatClient | None = field(default=None, repr=False)
    name: str = "llm"
    _emit: Callable[[str, dict[str, Any]], None] | None = field(default=None, repr=False)

    def bind_events(self, emit: Callable[[str, dict[str, Any]], None]) -> None:
        """Put the request on the trial's stream as an ``llm`` event (the trial loop binds it)."""
        self._emit = emit

    def extract(self, trajectory: Trajectory, goal: Goal, lab_id: str) -> list[Experience]:
        records = super().extract(trajectory, goal, lab_id)
        if not records:
            return records
        client = self.client or ChatClient(base_url=self.base_url, model=self.model, api_key=self.api_key, timeout_s=self.timeout_s, cassette=self.cassette)
        try:
            reply = client.chat(self.messages(records, goal, trajectory), max_tokens=self.max_tokens, response_format={"type": "json_object"})
        except LLMError as exc:
            self._log(error=exc)
            log.warning("LLM strategist: keeping deterministic texts (%s)", exc)
            return records
        finally:
            if client is not self.client:
                client.close()
        try:
            texts = checked_texts(reply.content, records, goal)
        except WireError as exc:
            self._log(reply=reply, parse_failure=exc.to_dict())
            log.warning("LLM strategist: keeping deterministic texts (%s: %s)", exc.code, exc)
            return records
        refused = [{"record": i, "reason": why} for i, (_, why) in enumerate(texts) if why]
        self._log(reply=reply, parse_failure={"code": "strategist.texts_refused", "message": "; ".join(f"record {r['record'] + 1}: {r['reason']}" for r in refused)} if refused else None)
        for rec, (text, why) in zip(records, texts):
            if not why:
                rec.text = text
        return records

    @staticmethod
    def messages(records: list[Experience], goal: Goal, trajectory: Trajectory) -> list[dict[str, str]]:
        """The request: the records (without clock readings) as JSON, and what to answer."""
        items = [{"kind": r.kind, "condition": r.condition, "payload": {k: v for k, v in r.payload.items() if k not in UNSHOWN}, "draft": r.text} for r in records]
        return [
            {"role": "system", "content": (
                "You write lab-notebook experience for a robot chemist. For each record, write one short, "
                "factual sentence (at most 30 words) that a person or an agent can act on. Use only the "
                "numbers given. Answer with JSON: {\"texts\": [one string per record, same order]}.")},
            {"role": "user", "content": json.dumps({"goal": goal.text(), "success": bool(trajectory.success), "records": items}, default=str)},
        ]

    def _log(self, **kw: Any) -> None:
        if self._emit is not None:
            self._emit("llm", llm_event("strategist", **kw))


def checked_texts(content: str | None, records: list[Experience], goal: Goal) -> list[tuple[str, str]]:
    """Each record's text from the model's reply, as (text, "") or ("", why it was refused).

    Raises:
        WireError: the reply is not exactly ``{"texts": [...]}`` with one entry per record.
    """
    obj = loads_strict(json_object_text(content))
    if not isinstance(obj, dict) or set(obj) != {"texts"} or not isinstance(obj["texts"], list):
        raise WireError("parse.bad_texts", 'the reply must be {"texts": [one string per record]} and nothing else')
    if len(obj["texts"]) != len(records):
        raise WireError("parse.bad_texts", f"expected {len(records)} texts, got {len(obj['texts'])}")
    out = []
    for raw, rec in zip(obj["texts"], records):
        if not isinstance(raw, str):
            out.append(("", f"not a string ({type(raw).__name__})"))
            continue
        text = summary(raw, TEXT_CHARS)
        if not text.strip():
            out.append(("", "empty"))
            continue
        unknown = [n for n in _NUMBER.findall(text) if not _given(n, rec, goal)]
        out.append(("", f"states numbers the record does not hold: {', '.join(unknown[:3])}") if unknown else (text, ""))
    return out


def _numbers(value: Any) -> list[float]:
    """Every number in a record's fields (values, and numbers written in its strings)."""
    out: list[float] = []
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            if math.isfinite(v):
                out.append(float(v))
        elif isinstance(v, str):
            out += [float(n) for n in _NUMBER.findall(v)]
        elif isinstance(v, dict):
            stack += list(v.values())
        elif isinstance(v, (list, tuple)):
            stack += list(v)
    return out


def _given(number: str, rec: Experience, goal: Goal) -> bool:
    """Whether ``number`` (as written in the text) is one of the record's at the precision it was
    written (0.087 stands for 0.0871, 8 for 8.3; a sign may be said in words: "fell by 0.4")."""
    value = float(number)
    decimals = len(number.split(".")[1]) if "." in number else 0
    tolerance = 0.5 * 10 ** -decimals + 1e-9
    known = _numbers([rec.payload, rec.condition, rec.text, goal.to_dict()])
    return any(abs(abs(value) - abs(k)) <= tolerance for k in known)
