"""The LLM Operator for text worlds: a ReAct-style prompt, retrieved experience as the only
added context, one command per reply, parsed strictly.

The model answers with a tool call ``act({"thought": ..., "command": ...})`` or, for servers
without tools, one JSON object ``{"thought": "...", "command": "..."}`` (``act`` mode drops
the thought). A reply that is not exactly that goes back to the model with the parse error, at
most ``max_retries`` times; then "look" is proposed. A gate block goes back with its remedy in
the next prompt. The prompt carries the goal, the Supervisor's last checkpoint, the last few
steps, the observation and the admissible commands.
"""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass
from typing import Any

from agents.household.goal import HouseholdGoal
from agents.household.methods import HouseholdMethod
from agents.household.player import SearchAdvice
from agents.household.state import TextState
from agents.loop.outcomes import Blocked
from agents.policies.llm_client import ChatClient, LLMError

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
    """

    name = "llm"

    def __init__(self, base_url: str | None = None, model: str | None = None, api_key: str | None = None, timeout_s: float = 60.0,
                 mode: str = "auto", max_retries: int = 2, history: int = 6, max_tokens: int = 96, client: ChatClient | None = None):
        self.client = client or ChatClient(base_url, model, api_key, timeout_s=timeout_s)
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

    def begin(self, goal: HouseholdGoal, advice: SearchAdvice, context: list[str], method: HouseholdMethod) -> None:
        self._goal, self._context, self._thoughts = goal, list(context), method.thoughts
        self._history.clear()
        self._feedback = None
        self._last = None

    def blocked(self, outcome: Blocked) -> None:
        block = outcome.block
        self._feedback = f"The gate refused {outcome.action['command']!r}: {block.message}. Remedy: {block.remedy}."

    def messages(self, s: TextState, checkpoint: dict[str, Any] | None) -> list[dict[str, str]]:
        assert self._goal is not None, "begin() first"
        if self._last is not None:
            self._history.append(f"> {self._last[1]}\n{s.last_text}")
            self._last = None
        parts = [f"Task: {self._goal.text}."]
        if self._context:
            parts.append("Experience from earlier tasks:\n" + "\n".join(f"- {c}" for c in self._context))
        if checkpoint:
            parts.append(f"Progress so far: {checkpoint['summary']}")
        if self._history:
            parts.append("Recent steps:\n" + "\n".join(self._history))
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
            reply = self._ask(msgs)
            raws.append(reply.content or json.dumps([{"name": c.name, "arguments": c.arguments} for c in reply.tool_calls]))
            try:
                thought, command = parse_reply(reply.content, reply.tool_calls, self._thoughts)
            except ReplyError as exc:
                msgs = msgs + [{"role": "assistant", "content": raws[-1] or ""},
                               {"role": "user", "content": f"That reply was not accepted: {exc}. Answer again."}]
                continue
            self._last = (thought, command)
            return LLMProposal(thought or f"send {command}", command, raws, attempt)
        self._last = ("", "look")
        return LLMProposal("no parseable reply; look around", "look", raws, self.max_retries + 1)

    def _ask(self, msgs: list[dict[str, str]]) -> Any:
        self.requests += 1
        if self.mode == "tools":
            try:
                return self.client.chat(msgs, tools=[TOOL], max_tokens=self.max_tokens)
            except LLMError as exc:
                if not (self._auto and exc.code == "llm.tools_unsupported"):
                    raise
                self.mode = "json"
        return self.client.chat(msgs, response_format={"type": "json_object"}, max_tokens=self.max_tokens)
