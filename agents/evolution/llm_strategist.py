"""The LLM Strategist: deterministic payloads, texts written by a language model.

Payloads always come from the deterministic fit (the planner computes with them); only the
texts a person or an LLM policy reads are rewritten, through an OpenAI-compatible chat
endpoint (the LLM policy's ``ChatClient``). Any failure keeps the deterministic texts.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass

from agents.evolution.strategist import Strategist
from agents.goals import Goal
from agents.loop.trajectory import Trajectory
from memory import Experience

log = logging.getLogger(__name__)


@dataclass
class LLMStrategist(Strategist):
    """Deterministic payloads, texts written by a language model (OpenAI-compatible endpoint).

    One chat request per trial: the records as JSON in, ``{"texts": [...]}`` out, one short
    sentence per record. Any failure (network, timeout, malformed JSON, wrong count) keeps the
    deterministic texts and logs a warning: extraction must never lose a trial's experience.
    """

    base_url: str = "http://127.0.0.1:8080/v1"
    model: str = "default"
    api_key: str = ""
    timeout_s: float = 60.0
    name: str = "llm"

    def extract(self, trajectory: Trajectory, goal: Goal, lab_id: str) -> list[Experience]:
        records = super().extract(trajectory, goal, lab_id)
        if not records:
            return records
        try:
            texts = self._texts(records, goal, trajectory)
        except Exception as exc:  # noqa: BLE001 - any failure falls back to the deterministic text
            log.warning("LLM strategist: keeping deterministic texts (%s)", exc)
            return records
        for rec, text in zip(records, texts):
            rec.text = text
        return records

    def _texts(self, records: list[Experience], goal: Goal, trajectory: Trajectory) -> list[str]:
        items = [{"kind": r.kind, "condition": r.condition, "payload": r.payload, "draft": r.text} for r in records]
        messages = [
            {"role": "system", "content": (
                "You write lab-notebook experience for a robot chemist. For each record, write one short, "
                "factual sentence (at most 30 words) that a person or an agent can act on. Use only the "
                "numbers given. Answer with JSON: {\"texts\": [one string per record, same order]}.")},
            {"role": "user", "content": json.dumps({"goal": goal.text(), "success": bool(trajectory.success), "records": items}, default=str)},
        ]
        reply = chat_completion(self.base_url, self.model, self.api_key, messages, self.timeout_s)
        texts = json.loads(_json_block(reply))["texts"]
        if not isinstance(texts, list) or len(texts) != len(records) or not all(isinstance(t, str) and t.strip() for t in texts):
            raise ValueError(f"expected {len(records)} texts, got {texts!r:.200}")
        return [t.strip()[:400] for t in texts]


def chat_completion(base_url: str, model: str, api_key: str, messages: list[dict[str, str]], timeout_s: float) -> str:
    """One chat-completions request through the LLM policy's client; returns the reply text.

    (``agents.policies.llm_client.ChatClient``: retries, error codes. Where that module is not
    installed, a bare httpx request does the same.)
    """
    try:
        from agents.policies.llm_client import ChatClient
    except ImportError:
        ChatClient = None  # noqa: N806
    if ChatClient is not None:
        client = ChatClient(base_url=base_url, model=model, api_key=api_key, timeout_s=timeout_s)
        try:
            reply = client.chat(messages, max_tokens=1024, response_format={"type": "json_object"})
        finally:
            client.close()
        if not reply.content:
            raise ValueError("the model's reply has no text")
        return reply.content
    import httpx

    headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
    resp = httpx.post(f"{base_url.rstrip('/')}/chat/completions", headers=headers, timeout=timeout_s,
                      json={"model": model, "messages": messages, "temperature": 0})
    resp.raise_for_status()
    return resp.json()["choices"][0]["message"]["content"]


def _json_block(text: str) -> str:
    m = re.search(r"\{.*\}", text, re.S)
    if not m:
        raise ValueError("no JSON object in the reply")
    return m.group(0)
