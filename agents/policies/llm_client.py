"""A small client for any OpenAI-compatible chat-completions endpoint (httpx, synchronous).

``POST {base_url}/chat/completions`` with ``model``, ``messages`` and optionally ``tools`` and
``response_format``; the bearer key goes in the ``Authorization`` header. Transport errors,
timeouts, 429 and 5xx are retried a bounded number of times; anything else is an ``LLMError``
with a code the policy can act on. The reply is checked for the shape the policy reads (one
choice with a message) and kept raw for the console.

A reply is untrusted: one deadline covers a whole request (connect, every byte of the body, the
retries), so a server that drips one byte a second cannot hold a step past ``timeout_s``; the body
is at most ``MAX_REPLY_BYTES`` and nested at most ``MAX_REPLY_DEPTH`` deep (checked before any
JSON parser sees it), and its text is normalised (``wire.clean``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from typing import Any

import httpx

from agents.policies.wire import clean, clean_text, json_depth

#: Largest reply body read, bytes (an action is a few hundred).
MAX_REPLY_BYTES = 1_000_000
#: Deepest JSON nesting of a reply body (the envelope is ~7 deep; wire bounds an action's own).
MAX_REPLY_DEPTH = 32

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
        deadline = time.monotonic() + self.timeout_s
        for attempt in range(self.http_retries + 1):
            if attempt:
                pause = min(0.25 * 2**attempt, 2.0)
                if time.monotonic() + pause >= deadline:
                    break
                time.sleep(pause)
            t0 = time.perf_counter()
            try:
                self.requests += 1
                status, raw = self._post(body, deadline)
            except httpx.TimeoutException as exc:
                last = LLMError("llm.timeout", f"no reply from {self.base_url} within {self.timeout_s:g} s ({type(exc).__name__})")
                continue
            except httpx.TransportError as exc:
                last = LLMError("llm.transport", f"cannot reach {self.base_url}: {str(exc)[:200]}")
                continue
            text = raw.decode("utf-8", errors="replace")
            if status == 429 or status >= 500:
                last = LLMError("llm.http", f"{self.base_url} answered HTTP {status}: {clean_text(text[:300])}", status)
                continue
            if status >= 400:
                snippet = clean_text(text[:500])
                code = "llm.tools_unsupported" if tools and ("tool" in snippet.lower() or "function" in snippet.lower()) else "llm.http"
                raise LLMError(code, f"{self.base_url} answered HTTP {status}: {snippet}", status)
            return _parse_reply(text, time.perf_counter() - t0)
        if last is None:
            last = LLMError("llm.timeout", f"no reply from {self.base_url} within {self.timeout_s:g} s")
        raise last

    def _post(self, body: dict[str, Any], deadline: float) -> tuple[int, bytes]:
        """POST the request and read the body by the request's one deadline and size bound."""
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise httpx.ReadTimeout("the request's deadline passed")
        timeout = httpx.Timeout(remaining)
        chunks: list[bytes] = []
        size = 0
        with self._http.stream("POST", "/chat/completions", json=body, timeout=timeout) as resp:
            for chunk in resp.iter_bytes():
                size += len(chunk)
                if size > MAX_REPLY_BYTES:
                    raise LLMError("llm.bad_response", f"the reply is larger than {MAX_REPLY_BYTES} bytes; refused unread")
                chunks.append(chunk)
                if time.monotonic() > deadline:
                    raise httpx.ReadTimeout(f"the reply was still arriving after {self.timeout_s:g} s")
            return resp.status_code, b"".join(chunks)


def _parse_reply(text: str, elapsed_s: float) -> ChatReply:
    if json_depth(text) > MAX_REPLY_DEPTH:
        raise LLMError("llm.bad_response", f"the endpoint's reply is nested more than {MAX_REPLY_DEPTH} deep; refused unparsed")
    try:
        data = clean(json.loads(text))
    except (ValueError, RecursionError):
        raise LLMError("llm.bad_response", f"the endpoint's reply is not JSON: {clean_text(text[:200])!r}") from None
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
        content = "".join(str(p.get("text", "")) for p in content if isinstance(p, dict)) if isinstance(content, list) else str(content)
    calls = []
    tool_calls = msg.get("tool_calls") or []
    if not isinstance(tool_calls, list):
        raise LLMError("llm.bad_response", "choices[0].message.tool_calls is not a list")
    for i, tc in enumerate(tool_calls):
        fn = tc.get("function") if isinstance(tc, dict) else None
        if not isinstance(fn, dict):
            raise LLMError("llm.bad_response", f"tool_calls[{i}] has no function")
        calls.append(ToolCall(str(tc.get("id", f"call_{i}"))[:64], fn.get("name"), fn.get("arguments")))
    finish = choice.get("finish_reason") if isinstance(choice, dict) else None
    return ChatReply(content, calls, finish if isinstance(finish, str) or finish is None else str(finish), data, elapsed_s)
