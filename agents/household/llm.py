"""The LLM Operator for text worlds: a ReAct-style prompt, retrieved experience as the only
added context, one command per reply, parsed strictly.

The model answers with a tool call ``act({"thought": ..., "command": ...})`` or, for servers
without tools, one JSON object ``{"thought": "...", "command": "..."}`` (``act`` mode drops
the thought). A reply that is not exactly that goes back to the model with the parse error, at
most ``max_retries`` times; then "look" is proposed. A gate block goes back with its remedy in
the next prompt. The prompt carries the goal, the Supervisor's last checkpoint, the last few
steps, the observation and the admissible commands; it is cut to the model's context window
less the reply (``context_tokens``): the oldest recent steps go first, then the retrieved
experience (the goal, the observation and the admissible commands are never cut).

Every request goes on the episode's event stream as an ``llm`` event (``bind_events``; tokens,
latency, retries, parse failures: ``agents.policies.llm_costs``), and a client given a cassette
track records or replays each request (``agents.policies.cassette``).
"""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

from agents.household.goal import HouseholdGoal
from agents.household.methods import HouseholdMethod
from agents.household.player import SearchAdvice
from agents.household.state import TextState
from agents.loop.outcomes import Blocked
from agents.policies.cassette import Track
from agents.policies.llm_client import ChatClient, ChatReply, LLMError
from agents.policies.llm_costs import llm_event, request_tokens
from agents.policies.prompt import PromptSize

SYSTEM = (
    "You play a household text game. Each turn you send exactly one command, chosen from the "
    "admissible commands listed. You can hold one object at a time. To heat, cool or clean an "
    "object: take it, go to a microwave, fridge or sinkbasin, then 'heat/cool/clean OBJ with "
    "APPLIANCE'. To look at an object under a lamp: take it, go to the lamp, 'use LAMP'. To put an "
    "object somewhere: take it, go there, 'move OBJ to RECEPTACLE'."
)
TOOL = {"type": "function", "function": {
    "name": "act", "description": "send one admissible command to the game",
    "parameters": {"type": "object", "properties": {"thought": {"type": "string"}, "command": {"type": "string"}},
                   "required": ["command"], "additionalProperties": False}}}


class ReplyError(ValueError):
    """The model's reply is not one command in the agreed shape."""


@dataclass(frozen=True)
class LLMProposal:
    intent: str
    command: str
    raw: list[str]
    parse_retries: int


def parse_reply(content: str | None, tool_calls: list[Any], thoughts: bool) -> tuple[str, str]:
    """(thought, command) from a reply: one ``act`` tool call, or one JSON object."""
    if tool_calls:
        if len(tool_calls) != 1 or tool_calls[0].name != "act":
            raise ReplyError("call the act tool exactly once")
        args = tool_calls[0].arguments
        if isinstance(args, str):
            try:
                args = json.loads(args)
            except json.JSONDecodeError as exc:
                raise ReplyError(f"the act arguments are not JSON: {exc.msg}") from None
        obj = args
    else:
        text = (content or "").strip()
        if text.startswith("```"):
            text = text.strip("`").removeprefix("json").strip()
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ReplyError(f"reply with one JSON object, not text ({exc.msg})") from None
    if not isinstance(obj, dict):
        raise ReplyError("the reply must be a JSON object")
    extra = set(obj) - {"thought", "command"}
    if extra:
        raise ReplyError(f"unexpected keys {sorted(extra)}; use only 'thought' and 'command'")
    command = obj.get("command")
    if not isinstance(command, str) or not command.strip():
        raise ReplyError("'command' must be a non-empty string")
    thought = obj.get("thought", "")
    if not isinstance(thought, str):
        raise ReplyError("'thought' must be a string")
    return thought.strip(), " ".join(command.strip().lower().split())


class HouseholdLLMPolicy:
    """Operator backed by a chat model (any OpenAI-compatible endpoint).

    Args:
        base_url, model, api_key, timeout_s: the endpoint (see `ChatClient`).
        mode: ``tools`` (an act tool call), ``json`` (JSON mode) or ``auto`` (tools, then JSON
            if the server refuses tools).
        max_retries: re-asks per step after a malformed reply.
        history: steps kept verbatim in the prompt after the last checkpoint.
        context_tokens: the model's context window; each prompt is cut to it less ``max_tokens``.
        cassette: a cassette track the client records every request into, or replays it from.
    """

    name = "llm"

    def __init__(self, base_url: str | None = None, model: str | None = None, api_key: str | None = None, timeout_s: float = 60.0,
                 mode: str = "auto", max_retries: int = 2, history: int = 6, max_tokens: int = 96, context_tokens: int = 4096,
                 cassette: Track | None = None, client: ChatClient | None = None):
        if context_tokens - max_tokens < 256:
            raise ValueError(f"a context of {context_tokens} tokens leaves no room for a prompt beside a {max_tokens}-token reply; give at least {max_tokens + 256}")
        self.client = client or ChatClient(base_url, model, api_key, timeout_s=timeout_s, cassette=cassette)
        self.prompt_budget = context_tokens - max_tokens
        self._emit: Callable[[str, dict[str, Any]], None] | None = None
        self._size: PromptSize | None = None
        self.mode = "tools" if mode == "auto" else mode
        self._auto = mode == "auto"
        self.max_retries, self.max_tokens = max_retries, max_tokens
        self._history: deque[str] = deque(maxlen=history)
        self._goal: HouseholdGoal | None = None
        self._context: list[str] = []
        self._thoughts = True
        self._feedback: str | None = None
        self._last: tuple[str, str] | None = None
        self.requests = 0

    def close(self) -> None:
        self.client.close()

    def bind_events(self, emit: Callable[[str, dict[str, Any]], None]) -> None:
        """Put one ``llm`` event per request on the episode's stream (the episode binds it)."""
        self._emit = emit

    def begin(self, goal: HouseholdGoal, advice: SearchAdvice, context: list[str], method: HouseholdMethod) -> None:
        self._goal, self._context, self._thoughts = goal, list(context), method.thoughts
        self._history.clear()
        self._feedback = None
        self._last = None

    def blocked(self, outcome: Blocked) -> None:
        block = outcome.block
        self._feedback = f"The gate refused {outcome.action['command']!r}: {block.message}. Remedy: {block.remedy}."

    def messages(self, s: TextState, checkpoint: dict[str, Any] | None) -> list[dict[str, str]]:
        """This step's prompt, cut to ``prompt_budget`` (what was cut: ``self._size``)."""
        assert self._goal is not None, "begin() first"
        if self._last is not None:
            self._history.append(f"> {self._last[1]}\n{s.last_text}")
            self._last = None
        history, context, cut = list(self._history), list(self._context), []
        while True:
            msgs = self._prompt(s, checkpoint, history, context)
            tokens = request_tokens(msgs)
            if tokens <= self.prompt_budget or not (history or context):
                break
            # The oldest step first, then the experience: the goal, observation and commands stay.
            part = "history" if history else "experience"
            if history:
                history.pop(0)
            else:
                context.pop()
            if part not in cut:
                cut.append(part)
        self._size = PromptSize(tokens, sum(len(m["content"]) for m in msgs), self.prompt_budget, tuple(cut))
        return msgs

    def _prompt(self, s: TextState, checkpoint: dict[str, Any] | None, history: list[str], context: list[str]) -> list[dict[str, str]]:
        assert self._goal is not None, "begin() first"
        parts = [f"Task: {self._goal.text}."]
        if context:
            parts.append("Experience from earlier tasks:\n" + "\n".join(f"- {c}" for c in context))
        if checkpoint:
            parts.append(f"Progress so far: {checkpoint['summary']}")
        if history:
            parts.append("Recent steps:\n" + "\n".join(history))
        parts.append(f"Observation: {s.last_text}")
        if s.inventory:
            parts.append(f"You hold: {', '.join(s.inventory)}")
        if self._feedback:
            parts.append(self._feedback)
        parts.append("Admissible commands: " + "; ".join(s.admissible))
        shape = '{"thought": "<one short sentence>", "command": "<one admissible command>"}' if self._thoughts else '{"command": "<one admissible command>"}'
        parts.append(f"Answer with the act tool or exactly one JSON object {shape}.")
        return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": "\n\n".join(parts)}]

    def propose(self, s: TextState, checkpoint: dict[str, Any] | None) -> LLMProposal:
        msgs = self.messages(s, checkpoint)
        self._feedback = None
        raws: list[str] = []
        for attempt in range(self.max_retries + 1):
            reply = self._ask(msgs, attempt)
            raws.append(reply.content or json.dumps([{"name": c.name, "arguments": c.arguments} for c in reply.tool_calls]))
            try:
                thought, command = parse_reply(reply.content, reply.tool_calls, self._thoughts)
            except ReplyError as exc:
                self._log(reply=reply, parse_failure={"code": "parse.reply", "message": str(exc)}, reask=attempt)
                msgs = msgs + [{"role": "assistant", "content": raws[-1] or ""},
                               {"role": "user", "content": f"That reply was not accepted: {exc}. Answer again."}]
                continue
            self._log(reply=reply, reask=attempt)
            self._last = (thought, command)
            return LLMProposal(thought or f"send {command}", command, raws, attempt)
        self._last = ("", "look")
        return LLMProposal("no parseable reply; look around", "look", raws, self.max_retries + 1)

    def _ask(self, msgs: list[dict[str, str]], reask: int) -> ChatReply:
        """One request (tools, or JSON mode); a failed one goes on the stream before it is raised."""
        self.requests += 1
        try:
            if self.mode == "tools":
                try:
                    return self.client.chat(msgs, tools=[TOOL], max_tokens=self.max_tokens)
                except LLMError as exc:
                    if not (self._auto and exc.code == "llm.tools_unsupported"):
                        raise
                    self._log(error=exc, reask=reask)
                    self.mode = "json"
            return self.client.chat(msgs, response_format={"type": "json_object"}, max_tokens=self.max_tokens)
        except LLMError as exc:
            self._log(error=exc, reask=reask)
            raise

    def _log(self, reask: int, **kw: Any) -> None:
        if self._emit is not None:
            self._emit("llm", llm_event("operator", prompt=self._size.to_dict() if self._size else None, reask=reask, **kw))
