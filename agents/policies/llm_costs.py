"""What a model costs: per request (an ``llm`` event) and per trial (``ModelCosts``).

Every chat request a trial makes (the Operator's steps and re-asks, the Act plan, the
Strategist's texts) becomes one ``llm`` event on the trial's stream: what was sent, what came
back, the prompt and completion tokens (the endpoint's ``usage`` when it reports one, else
counted here, and the event says which), the latency of all its HTTP attempts, the transport
retries, whether the reply failed to parse and whether the model refused. ``ModelCosts`` sums
those events into the trial's totals (the headless JSON, the bank's trial row, the report).

Counting, when an endpoint reports no usage: ``count_tokens`` is a deliberately generous
estimate (a word or a punctuation mark is a token, and no fewer tokens than a third of the
characters), so a prompt kept under a budget by this count fits the window of a real tokenizer
(measured against SmolLM2's and Gemma 3's tokenizers in docs/agents.md).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, fields
from typing import Any

_PIECES = re.compile(r"\w+|[^\w\s]", re.UNICODE)
#: Characters per token at the least (JSON, numbers and ids tokenise densely).
CHARS_PER_TOKEN = 3.0


def count_tokens(text: str) -> int:
    """An upper-side estimate of the tokens in ``text`` (see the module docstring)."""
    if not text:
        return 0
    return max(len(_PIECES.findall(text)), math.ceil(len(text) / CHARS_PER_TOKEN))


def request_tokens(messages: list[dict[str, Any]], tools: list[dict[str, Any]] | None = None) -> int:
    """Estimated prompt tokens of a chat request: every message's text, its role, the tools."""
    n = 0
    for m in messages:
        n += 4 + count_tokens(str(m.get("content") or ""))  # role and the template's separators
    if tools:
        n += count_tokens(json.dumps(tools, separators=(",", ":")))
    return n


@dataclass(frozen=True)
class Usage:
    """Tokens of one request: from the endpoint's ``usage``, or ``counted`` here."""

    prompt_tokens: int
    completion_tokens: int
    counted: bool = False

    @classmethod
    def of_reply(cls, usage: Any, messages: list[dict[str, Any]], tools: list[dict[str, Any]] | None, reply_text: str) -> "Usage":
        """The endpoint's figures when it gave both as non-negative integers; else counted."""
        if isinstance(usage, dict):
            p, c = usage.get("prompt_tokens"), usage.get("completion_tokens")
            if all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 10**9 for v in (p, c)):
                return cls(int(p), int(c))
        return cls(request_tokens(messages, tools), count_tokens(reply_text), counted=True)


@dataclass
class ModelCosts:
    """A trial's model costs, summed from its ``llm`` events (``add``).

    ``requests`` chat requests, of which ``errors`` got no reply (the endpoint failed);
    ``prompt_tokens`` and ``completion_tokens`` (``counted_requests`` of them counted here, the
    rest from the endpoint); ``latency_s`` summed over requests; ``http_retries`` transport
    retries; ``parse_failures`` replies refused as malformed (each re-ask is a request too);
    ``refusals`` replies in which the model declined (an OpenAI ``refusal``, or the finish reason
    ``content_filter``); ``max_prompt_tokens`` the largest prompt of the trial.
    """

    requests: int = 0
    errors: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    counted_requests: int = 0
    latency_s: float = 0.0
    http_retries: int = 0
    parse_failures: int = 0
    refusals: int = 0
    max_prompt_tokens: int = 0

    def add(self, data: dict[str, Any]) -> None:
        """Count one ``llm`` event's payload."""
        self.requests += 1
        self.errors += 1 if data.get("error") else 0
        p, c = int(data.get("prompt_tokens") or 0), int(data.get("completion_tokens") or 0)
        self.prompt_tokens += p
        self.completion_tokens += c
        self.counted_requests += 1 if data.get("tokens_counted") else 0
        self.latency_s = round(self.latency_s + float(data.get("latency_s") or 0.0), 6)
        self.http_retries += int(data.get("http_retries") or 0)
        self.parse_failures += 1 if data.get("parse_failure") else 0
        self.refusals += 1 if data.get("refusal") else 0
        self.max_prompt_tokens = max(self.max_prompt_tokens, p)

    def __call__(self, event: dict[str, Any]) -> None:
        """As a stream subscriber: counts ``llm`` events, ignores the rest."""
        if event.get("type") == "llm":
            self.add(event.get("data") or {})

    @property
    def tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens

    def to_dict(self) -> dict[str, Any]:
        return {**{f.name: getattr(self, f.name) for f in fields(self)}, "tokens": self.tokens}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ModelCosts":
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d})


def llm_event(purpose: str, *, reply: Any = None, error: Any = None, parse_failure: dict[str, Any] | None = None,
              prompt: dict[str, Any] | None = None, reask: int = 0) -> dict[str, Any]:
    """The payload of one ``llm`` event: a request, its reply (or error) and what it cost.

    Args:
        purpose: ``operator`` (a step), ``plan`` (Act's one plan) or ``strategist``.
        reply: The ``ChatReply``; or ``error``: the ``LLMError`` (no reply).
        parse_failure: ``{"code", "message"}`` when the reply was refused as malformed.
        prompt: The prompt's size (``prompt.PromptSize.to_dict()``) when it was budgeted.
        reask: 0 for a step's first request, n for its n-th re-ask after a refusal.
    """
    source = reply if reply is not None else error
    request = dict(getattr(source, "request", None) or {})
    data: dict[str, Any] = {"purpose": purpose, "model": request.get("model"), "reask": reask, "request": request}
    if reply is not None:
        usage = reply.usage
        data.update(reply={"content": reply.content, "tool_calls": [{"name": c.name, "arguments": c.arguments} for c in reply.tool_calls], "finish_reason": reply.finish_reason},
                    error=None, prompt_tokens=usage.prompt_tokens, completion_tokens=usage.completion_tokens, tokens_counted=usage.counted,
                    latency_s=round(reply.elapsed_s, 6), http_retries=reply.http_retries, refusal=reply.refusal)
    else:
        # No reply: the prompt was still sent (and is paid for by some endpoints); counted.
        data.update(reply=None, error={"code": getattr(error, "code", "llm.error"), "message": str(error)[:500]},
                    prompt_tokens=request_tokens(request.get("messages") or [], request.get("tools")), completion_tokens=0, tokens_counted=True,
                    latency_s=round(float(getattr(error, "latency_s", 0.0)), 6), http_retries=int(getattr(error, "http_retries", 0)), refusal=None)
    data["parse_failure"] = parse_failure
    data["prompt"] = prompt
    return data
