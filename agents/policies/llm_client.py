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

Every reply carries what its request cost (tokens from the endpoint's ``usage`` or counted,
latency, transport retries; ``llm_costs``), and a client given a cassette track records every
request with its attempts, or replays them without opening a connection (``cassette``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from typing import Any

import httpx

from agents.policies.cassette import Attempt, Track
from agents.policies.llm_costs import Usage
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
    """``code``: llm.timeout | llm.transport | llm.http | llm.tools_unsupported | llm.bad_response.

    ``request`` is the body that was sent, ``latency_s`` the time of all its attempts and
    ``http_retries`` the attempts after the first (for the request's cost, ``llm_costs``).
    """

    def __init__(self, code: str, message: str, status: int | None = None):
        super().__init__(message)
        self.code = code
        self.status = status
        self.request: dict[str, Any] = {}
        self.latency_s = 0.0
        self.http_retries = 0


@dataclass(frozen=True)
class ToolCall:
    id: str
    name: str
    arguments: Any  # a JSON string (OpenAI), or an object from servers that decode it


@dataclass
class ChatReply:
    """One request's reply: what the model said, and what the request cost.

    ``elapsed_s`` is the latency of all the request's attempts, s; ``usage`` its tokens (the
    endpoint's, or counted); ``refusal`` the model's refusal text when it declined (OpenAI's
    ``message.refusal``, or the finish reason ``content_filter``).
    """

    content: str | None
    tool_calls: list[ToolCall]
    finish_reason: str | None
    raw: dict[str, Any] = field(repr=False, default_factory=dict)
    elapsed_s: float = 0.0
    usage: Usage = field(default_factory=lambda: Usage(0, 0, counted=True))
    http_retries: int = 0
    refusal: str | None = None
    request: dict[str, Any] = field(repr=False, default_factory=dict)

    def text(self) -> str:
        """The reply as text (content, or the tool calls as JSON), for counting tokens."""
        calls = [{"name": c.name, "arguments": c.arguments} for c in self.tool_calls]
        return (self.content or "") + (json.dumps(calls, default=str) if calls else "")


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
        api_key: Bearer key ("" for local servers without one). Never recorded.
        timeout_s: Per request (connect, read, write, the retries), s.
        http_retries: Extra attempts after a timeout, a transport error, 429 or 5xx.
        transport: An httpx transport (tests pass a mock one).
        cassette: A cassette track (``agents.policies.cassette``): in record mode every request
            and its attempts are appended to it; in replay mode the client opens no connection
            at all and answers from the track, or raises ``CassetteMismatch``.
    """

    def __init__(self, base_url: str | None = None, model: str | None = None, api_key: str | None = None, timeout_s: float = 60.0, http_retries: int = 1,
                 transport: httpx.BaseTransport | None = None, cassette: Track | None = None):
        self.base_url, self.model, api_key = resolve_settings(base_url, model, api_key)
        self.timeout_s = float(timeout_s)
        self.http_retries = max(0, int(http_retries))
        self.cassette = cassette
        headers = {"Content-Type": "application/json"}
        if api_key:
            headers["Authorization"] = f"Bearer {api_key}"
        replaying = cassette is not None and cassette.replaying
        # A replay never opens a connection: nothing can reach an endpoint by mistake.
        self._http = None if replaying else httpx.Client(base_url=self.base_url, headers=headers, timeout=httpx.Timeout(self.timeout_s), transport=transport)
        self.requests = 0

    def close(self) -> None:
        if self._http is not None:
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
        """One chat-completions request, its retries within one deadline; the checked reply.

        Raises:
            LLMError: no usable reply (the code says why), with the request's cost on it.
            CassetteMismatch: replaying, and this is not the recorded request.
        """
        body: dict[str, Any] = {"model": self.model, "messages": messages, "max_tokens": int(max_tokens), "temperature": float(temperature), "stream": False}
        if seed is not None:
            body["seed"] = int(seed)
        if tools:
            body["tools"] = tools
            if tool_choice:
                body["tool_choice"] = tool_choice
        if response_format is not None:
            body["response_format"] = response_format
        recorded = self.cassette.play(body) if self.cassette is not None and self.cassette.replaying else None
        attempts: list[Attempt] = []
        try:
            reply = self._attempts(body, attempts, recorded)
        except LLMError as exc:
            exc.request, exc.latency_s, exc.http_retries = body, round(sum(a.latency_s for a in attempts), 6), max(0, len(attempts) - 1)
            raise
        finally:
            if self.cassette is not None and not self.cassette.replaying:
                self.cassette.record(body, attempts, self.base_url)
        reply.elapsed_s, reply.http_retries, reply.request = round(sum(a.latency_s for a in attempts), 6), len(attempts) - 1, body
        reply.usage = Usage.of_reply(reply.raw.get("usage"), messages, tools, reply.text())
        return reply

    def _attempts(self, body: dict[str, Any], attempts: list[Attempt], recorded: list[Attempt] | None) -> ChatReply:
        """Try until a reply, a final error, the retries or the deadline run out. Replaying,
        the recorded attempts are taken one by one instead (no pause, no connection)."""
        last: LLMError | None = None
        deadline = time.monotonic() + self.timeout_s
        tries = len(recorded) if recorded is not None else self.http_retries + 1
        for n in range(tries):
            if n and recorded is None:
                pause = min(0.25 * 2**n, 2.0)
                if time.monotonic() + pause >= deadline:
                    break
                time.sleep(pause)
            self.requests += 1
            attempt = recorded[n] if recorded is not None else self._attempt(body, deadline)
            attempts.append(attempt)
            try:
                return self._settle(attempt, bool(body.get("tools")))
            except _Transient as exc:
                last = exc.error
        if last is None:
            last = LLMError("llm.timeout", f"no reply from {self.base_url} within {self.timeout_s:g} s")
        raise last

    def _attempt(self, body: dict[str, Any], deadline: float) -> Attempt:
        """One live POST, as the cassette keeps it: status and body text, or the error."""
        t0 = time.perf_counter()

        def took() -> float:  # rounded as the cassette stores it, so a replay costs the same
            return round(time.perf_counter() - t0, 6)

        try:
            status, raw = self._post(body, deadline)
        except httpx.TimeoutException as exc:
            return Attempt(took(), error_code="llm.timeout", error_message=f"no reply from {self.base_url} within {self.timeout_s:g} s ({type(exc).__name__})")
        except httpx.TransportError as exc:
            return Attempt(took(), error_code="llm.transport", error_message=f"cannot reach {self.base_url}: {str(exc)[:200]}")
        except LLMError as exc:
            return Attempt(took(), error_code=exc.code, error_message=str(exc))
        return Attempt(took(), status=status, body=raw.decode("utf-8", errors="replace"))

    def _settle(self, attempt: Attempt, sent_tools: bool) -> ChatReply:
        """The attempt's reply, or its error: ``_Transient`` (retry) or ``LLMError`` (final)."""
        if attempt.error_code is not None:
            error = LLMError(attempt.error_code, attempt.error_message or attempt.error_code)
            if attempt.error_code in ("llm.timeout", "llm.transport"):
                raise _Transient(error)
            raise error
        status, text = int(attempt.status or 0), attempt.body or ""
        if status == 429 or status >= 500:
            raise _Transient(LLMError("llm.http", f"{self.base_url} answered HTTP {status}: {clean_text(text[:300])}", status))
        if status >= 400:
            snippet = clean_text(text[:500])
            code = "llm.tools_unsupported" if sent_tools and ("tool" in snippet.lower() or "function" in snippet.lower()) else "llm.http"
            raise LLMError(code, f"{self.base_url} answered HTTP {status}: {snippet}", status)
        return _parse_reply(text, attempt.latency_s)

    def _post(self, body: dict[str, Any], deadline: float) -> tuple[int, bytes]:
        """POST the request and read the body by the request's one deadline and size bound."""
        assert self._http is not None, "a replaying client posts nothing"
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


class _Transient(Exception):
    """An attempt worth repeating (timeout, transport error, 429, 5xx), carrying its error."""

    def __init__(self, error: LLMError):
        super().__init__(str(error))
        self.error = error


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
    finish = finish if isinstance(finish, str) or finish is None else str(finish)
    refusal = msg.get("refusal")
    if not (isinstance(refusal, str) and refusal.strip()):
        refusal = "the endpoint filtered the reply (finish_reason content_filter)" if finish == "content_filter" else None
    return ChatReply(content, calls, finish, data, elapsed_s, refusal=refusal[:500] if refusal else None)
