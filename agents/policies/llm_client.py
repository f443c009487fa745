"""A small client for any OpenAI-compatible chat-completions endpoint (httpx, synchronous).

``POST {base_url}/chat/completions`` with ``model``, ``messages`` and optionally ``tools`` and
``response_format``; the bearer key goes in the ``Authorization`` header. Transport errors,
timeouts, 429 and 5xx are retried a bounded number of times; anything else is an ``LLMError``
with a code the policy can act on. The reply is checked for the shape the policy reads (one
choice with a message) and kept raw for the console.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

import httpx

ENV_BASE_URL = "LABCONSOLE_LLM_BASE_URL"
ENV_MODEL = "LABCONSOLE_LLM_MODEL"
ENV_API_KEY = "LABCONSOLE_LLM_API_KEY"
DEFAULT_BASE_URL = "http://127.0.0.1:8080/v1"


class LLMError(Exception):
    """``code``: llm.timeout | llm.transport | llm.http | llm.tools_unsupported | llm.bad_response."""

    def __init__(self, code: str, message: str, status: int | None = None):
        super().__init__(message)
        self.code = code
        self.status = status


@dataclass(frozen=True)
class ToolCall:
    id: str
    name: str
    arguments: Any  # a JSON string (OpenAI), or an object from servers that decode it


@dataclass
class ChatReply:
    content: str | None
    tool_calls: list[ToolCall]
    finish_reason: str | None
    raw: dict[str, Any] = field(repr=False, default_factory=dict)
    elapsed_s: float = 0.0


def resolve_settings(base_url: str | None = None, model: str | None = None, api_key: str | None = None) -> tuple[str, str, str]:
    """Settings from arguments, else the environment, else local defaults.

    ``LABCONSOLE_LLM_BASE_URL``, ``LABCONSOLE_LLM_MODEL``, ``LABCONSOLE_LLM_API_KEY`` (falling
    back to ``OPENAI_API_KEY``).
    """
    base = base_url or os.environ.get(ENV_BASE_URL) or DEFAULT_BASE_URL
    name = model or os.environ.get(ENV_MODEL) or "default"
    key = api_key if api_key is not None else os.environ.get(ENV_API_KEY, os.environ.get("OPENAI_API_KEY", ""))
    return base.rstrip("/"), name, key or ""


class ChatClient:
    """One endpoint, one model.

    Args:
        base_url: e.g. ``https://api.openai.com/v1`` or ``http://127.0.0.1:8080/v1``.
        model: The model name the endpoint expects.
        api_key: Bearer key ("" for local servers without one).
        timeout_s: Per request (connect, read, write), s.
        http_retries: Extra attempts after a timeout, a transport error, 429 or 5xx.
        transport: An httpx transport (tests pass a mock one).
    """

    def __init__(self, base_url: str | None = None, model: str | None = None, api_key: str | None = None, timeout_s: float = 60.0, http_retries: int = 1, transport: httpx.BaseTransport | None = None):
        self.base_url, self.model, api_key = resolve_settings(base_url, model, api_key)
        self.timeout_s = float(timeout_s)
        self.http_retries = max(0, int(http_retries))
        headers = {"Content-Type": "application/json"}
        if api_key:
            headers["Authorization"] = f"Bearer {api_key}"
        self._http = httpx.Client(base_url=self.base_url, headers=headers, timeout=httpx.Timeout(self.timeout_s), transport=transport)
        self.requests = 0

    def close(self) -> None:
        self._http.close()

    def chat(
        self,
        messages: list[dict[str, Any]],
        *,
        tools: list[dict[str, Any]] | None = None,
        tool_choice: str | None = None,
        response_format: dict[str, Any] | None = None,
        max_tokens: int = 256,
        temperature: float = 0.0,
        seed: int | None = 0,
    ) -> ChatReply:
        body: dict[str, Any] = {"model": self.model, "messages": messages, "max_tokens": int(max_tokens), "temperature": float(temperature), "stream": False}
        if seed is not None:
            body["seed"] = int(seed)
        if tools:
            body["tools"] = tools
            if tool_choice:
                body["tool_choice"] = tool_choice
        if response_format is not None:
            body["response_format"] = response_format
        last: LLMError | None = None
        for attempt in range(self.http_retries + 1):
            if attempt:
                time.sleep(min(0.25 * 2**attempt, 2.0))
            t0 = time.perf_counter()
            try:
                self.requests += 1
                resp = self._http.post("/chat/completions", json=body)
            except httpx.TimeoutException as exc:
                last = LLMError("llm.timeout", f"no reply from {self.base_url} within {self.timeout_s:g} s ({type(exc).__name__})")
                continue
            except httpx.TransportError as exc:
                last = LLMError("llm.transport", f"cannot reach {self.base_url}: {exc}")
                continue
            if resp.status_code == 429 or resp.status_code >= 500:
                last = LLMError("llm.http", f"{self.base_url} answered HTTP {resp.status_code}: {resp.text[:300]}", resp.status_code)
                continue
            if resp.status_code >= 400:
                text = resp.text[:500]
                code = "llm.tools_unsupported" if tools and ("tool" in text.lower() or "function" in text.lower()) else "llm.http"
                raise LLMError(code, f"{self.base_url} answered HTTP {resp.status_code}: {text}", resp.status_code)
            return _parse_reply(resp, time.perf_counter() - t0)
        assert last is not None
        raise last


def _parse_reply(resp: httpx.Response, elapsed_s: float) -> ChatReply:
    try:
        data = resp.json()
    except ValueError:
        raise LLMError("llm.bad_response", f"the endpoint's reply is not JSON: {resp.text[:200]!r}") from None
    try:
        choice = data["choices"][0]
        msg = choice["message"]
    except (KeyError, IndexError, TypeError):
        raise LLMError("llm.bad_response", f"the endpoint's reply has no choices[0].message: {str(data)[:200]}") from None
    if not isinstance(msg, dict):
        raise LLMError("llm.bad_response", "choices[0].message is not an object")
    content = msg.get("content")
    if content is not None and not isinstance(content, str):
        # Some servers send content parts: keep the text ones.
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict)) if isinstance(content, list) else str(content)
    calls = []
    for i, tc in enumerate(msg.get("tool_calls") or []):
        fn = tc.get("function") if isinstance(tc, dict) else None
        if not isinstance(fn, dict):
            raise LLMError("llm.bad_response", f"tool_calls[{i}] has no function")
        calls.append(ToolCall(str(tc.get("id", f"call_{i}")), fn.get("name"), fn.get("arguments")))
    return ChatReply(content, calls, choice.get("finish_reason"), data, elapsed_s)
