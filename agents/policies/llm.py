"""The LLM policy: any OpenAI-compatible chat-completions endpoint as the Operator.

Each step the model gets the context (``agents.policies.prompt``) and answers with one action:
a tool call (tools built from the LabSkill schemas) or, for servers without tool support, one
JSON object (JSON mode, optionally schema-constrained). The reply is parsed strictly
(``agents.policies.wire``) and checked against the gate's interface layer; a refusal goes back
to the model with the reason, at most ``max_retries`` times per step. What is still malformed
after that is proposed as it is, and the gate blocks it (an intercept, on the record). Blocks,
vetoes and faults of earlier steps come back to the model in the next prompt; after
``max_blocks`` refusals in a row (a digital tool call in between does not reset the count), or
``2 * max_blocks + 2`` replies in a row that moved nothing in the lab, the policy stops the
trial, empty-handed.

A semantic skill the model picks (``add_reagent``) is expanded here into its atomic steps, each
proposed, gated and dispatched on its own; a refusal of any step drops the rest and asks the
model again. Digital tools are dispatched like any action and answered on the agent's side; the
answer is in the next prompt. The raw replies of every attempt ride on the proposal for the
console.

Each request is one ``llm`` event on the trial's stream (``bind_events``: what was sent, the
reply, tokens, latency, retries, a parse failure, a refusal, the prompt's size; ``llm_costs``).
The prompt fits ``context_tokens`` less the reply (``prompt.step_messages`` says what is cut).
Given a cassette track, the client records every request, or replays them with no endpoint.
"""

from __future__ import annotations

import json
from collections import deque
from typing import Any, Callable

from agents.safety import gate as gate_mod
from agents.goals import Goal
from agents.policies.planner.recovery import same_action
from agents.skills.labskill import ALL_SKILLS, TOOLS, action, expand, tool_definitions
from agents.methods import Method
from agents.policies.operator import OperatorContext, Proposal
from agents.policies import prompt
from agents.policies.cassette import Track
from agents.policies.llm_client import ChatClient, ChatReply, LLMError
from agents.policies.llm_costs import llm_event, request_tokens
from agents.policies.wire import WireError, action_from_tool_call, parse_plan, parse_reply_content

MODES = ("auto", "tools", "json")
RESPONSE_FORMATS = ("json_object", "json_schema", "none")
_TRANSIENT = ("llm.timeout", "llm.transport", "llm.http")
_TOOL_NAMES = frozenset(s.name for s in TOOLS)


def action_schema(names: list[str]) -> dict[str, Any]:
    """A JSON schema of one wire action among ``names`` (for schema-constrained JSON mode)."""
    variants = [
        {
            "type": "object",
            "properties": {"intent": {"type": "string", "maxLength": 80}, "action": {"const": n}, "args": ALL_SKILLS[n].args_schema},
            "required": ["action", "args"],
            "additionalProperties": False,
        }
        for n in names
    ]
    return variants[0] if len(variants) == 1 else {"oneOf": variants}


class LLMPolicy:
    """Operator backed by a chat model.

    Args:
        base_url, model, api_key: The endpoint (default: ``LABCONSOLE_LLM_*`` environment).
        timeout_s: Per request, s.
        mode: ``auto`` (tools; JSON when the server refuses tools or answers in text),
            ``tools`` or ``json``.
        response_format: JSON mode's ``response_format``: ``json_object``, ``json_schema``
            (constrained to the action schemas; llama.cpp and OpenAI support it) or ``none``.
        max_retries: Re-asks per step after a malformed reply.
        max_tokens, temperature, seed: Sampling (temperature 0 and a seed: repeatable).
        skills: Which skills the model is offered (default: all).
        max_blocks: Refusals in a row (gate, veto, fault) before the policy stops the trial.
        http_retries: Transport-level retries per request.
        context_tokens: The model's context window, tokens: each step's prompt (tools included)
            is kept within it less ``max_tokens`` (``prompt.step_messages``).
        cassette: A cassette track to record every request into, or to replay them from.
        client: A ready ``ChatClient`` (tests pass one with a mock transport).
    """

    name = "llm"

    def __init__(
        self,
        base_url: str | None = None,
        model: str | None = None,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        *,
        mode: str = "auto",
        response_format: str = "json_object",
        max_retries: int = 2,
        max_tokens: int = 200,
        temperature: float = 0.0,
        seed: int | None = 0,
        skills: list[str] | None = None,
        max_blocks: int = 4,
        http_retries: int = 1,
        context_tokens: int = 4096,
        cassette: Track | None = None,
        client: ChatClient | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"unknown LLM mode {mode!r}; use one of {', '.join(MODES)}")
        if response_format not in RESPONSE_FORMATS:
            raise ValueError(f"unknown response_format {response_format!r}; use one of {', '.join(RESPONSE_FORMATS)}")
        unknown = sorted(set(skills or []) - set(ALL_SKILLS))
        if unknown:
            raise ValueError(f"unknown skills {unknown}; valid: {', '.join(ALL_SKILLS)}")
        if context_tokens - max_tokens < 256:
            raise ValueError(f"a context of {context_tokens} tokens leaves no room for a prompt beside a {max_tokens}-token reply; give at least {max_tokens + 256}")
        self.client = client or ChatClient(base_url, model, api_key, timeout_s=timeout_s, http_retries=http_retries, cassette=cassette)
        self.prompt_budget = context_tokens - max_tokens
        self._emit: Callable[[str, dict[str, Any]], None] | None = None
        self.mode, self.response_format = mode, response_format
        self.max_retries, self.max_tokens, self.temperature, self.seed = max(0, max_retries), max_tokens, temperature, seed
        self.skill_names = list(skills) if skills else list(ALL_SKILLS)
        if "finish" not in self.skill_names:
            self.skill_names.append("finish")
        self.max_blocks = max_blocks
        self.tools = tool_definitions(self.skill_names)
        self.tools_refused = mode == "json"
        self.goal: Goal | None = None
        self.method: Method | None = None

    # ------------------------------------------------------------------ Policy protocol

    def bind_events(self, emit: Callable[[str, dict[str, Any]], None]) -> None:
        """Put one ``llm`` event per request on a trial's stream (the trial loop binds it)."""
        self._emit = emit

    def reset(self, goal: Goal, method: Method) -> None:
        self.goal, self.method = goal, method
        #: (intent, action, the experience ids the prompt that chose it quoted)
        self.queue: deque[tuple[str, dict[str, Any], tuple[str, ...]]] = deque()
        self.refusals = 0
        self.idle = 0  # replies in a row that moved nothing in the lab (refusals, tool calls)
        self.planned = False
        self.last_raw = ""
        self.turns: list[dict[str, Any]] = []  # every request's attempts (for tests and the console)
        self.last_proposed: Any = None
        self.blocked: Any = None  # the action the gate or a person refused last, until another one goes

    def propose(self, ctx: OperatorContext) -> Proposal:
        assert self.method is not None, "call reset() first"
        refused = ctx.last_exception is not None and ctx.last_exception.get("source") in ("gate", "human")
        self.blocked = self.last_proposed if refused else None
        if ctx.last_exception is not None:
            self.refusals += 1
            self.idle += 1
            if self.method.replans:
                self.queue.clear()  # the rest of an expanded skill no longer fits
        elif ctx.history and ctx.history[-1].get("action", {}).get("action") in _TOOL_NAMES:
            # A digital tool (a note, a lookup) is no progress in the lab: it neither resets the
            # refusals nor lets a model that interleaves notes with refused actions run on.
            self.idle += 1
        else:
            self.refusals = self.idle = 0
        if self.refusals > self.max_blocks or self.idle > 2 * self.max_blocks + 2:
            last = ctx.last_exception.get("code") if ctx.last_exception else "tool calls only"
            return self._stop(ctx, f"stopped: {self.refusals} refusals and {self.idle} replies without progress in the lab in a row (last: {last})")
        if self.queue:
            return self._next(ctx)
        if self.method.name == "act":
            return self._act(ctx)
        result = self._ask(ctx)
        if isinstance(result, Proposal):
            return result
        act, intent, used = result
        self._enqueue(intent or act["action"], act, ctx, used)
        return self._next(ctx)

    # ------------------------------------------------------------------ helpers

    def _proposal(self, intent: str, act: Any, ctx: OperatorContext, used: tuple[str, ...] = ()) -> Proposal:
        if isinstance(act, dict) and act.get("action") == "grasp" and isinstance(act.get("args"), dict) and "at" not in act["args"]:
            obj = ctx.state.obj(act["args"].get("object", ""))
            if obj is not None and obj.pose is not None:
                # Grounding: the model names the object, the Observer knows where it is.
                act = {"action": "grasp", "args": {**act["args"], "at": [round(v, 4) for v in obj.pose[:3]]}}
        self.last_proposed = act
        return Proposal(intent, act, self.last_raw, used_experience=list(used))

    def _next(self, ctx: OperatorContext) -> Proposal:
        """The next queued step (of an expanded skill or the Act plan), citing what its ask quoted."""
        intent, act, used = self.queue.popleft()
        return self._proposal(intent, act, ctx, used)

    def _enqueue(self, intent: str, act: dict[str, Any], ctx: OperatorContext, used: tuple[str, ...] = ()) -> None:
        steps = expand(act, ctx.inventory, ctx.state if ctx.structured_state else None, ctx.limits if ctx.structured_state else None)
        for i, step in enumerate(steps):
            self.queue.append((intent if len(steps) == 1 else f"{intent} ({i + 1}: {step['action']})", step, used))

    def _stop(self, ctx: OperatorContext, report: str) -> Proposal:
        self.queue.clear()
        if ctx.state.A.holding is not None:
            self.queue.append(("stop", action("finish", report=report), ()))
            return self._proposal(f"put {ctx.state.A.holding} back before stopping", action("place", location="home"), ctx)
        return self._proposal("stop", action("finish", report=report), ctx)

    def _chat(self, messages: list[dict[str, Any]]) -> ChatReply:
        kw = dict(max_tokens=self.max_tokens, temperature=self.temperature, seed=self.seed)
        if not self.tools_refused:
            try:
                return self.client.chat(messages, tools=self.tools, tool_choice="auto", **kw)
            except LLMError as exc:
                if exc.code != "llm.tools_unsupported" or self.mode == "tools":
                    raise
                self.tools_refused = True  # this server has no tool calling: JSON from now on
        fmt: dict[str, Any] | None = None
        if self.response_format == "json_object":
            fmt = {"type": "json_object"}
        elif self.response_format == "json_schema":
            fmt = {"type": "json_schema", "json_schema": {"name": "action", "strict": True, "schema": action_schema(self.skill_names)}}
        return self.client.chat(messages, response_format=fmt, **kw)

    def _ask(self, ctx: OperatorContext) -> tuple[dict[str, Any], str, tuple[str, ...]] | Proposal:
        """One step's request with bounded re-asks; (action, intent, experience ids quoted), or a
        Proposal when the reply stayed malformed (the gate will block it) or the endpoint failed."""
        json_mode = self.tools_refused
        messages, size = prompt.step_messages(ctx, self.skill_names, json_mode, self.prompt_budget, None if json_mode else self.tools)
        attempts: list[dict[str, Any]] = []
        candidate: Any = None
        endpoint_error: LLMError | None = None
        for reask in range(1 + self.max_retries):
            sized = {**size.to_dict(), "tokens_est": request_tokens(messages, None if self.tools_refused else self.tools)} if reask else size.to_dict()
            try:
                reply = self._chat(messages)
            except LLMError as exc:
                attempts.append({"error": exc.code, "message": str(exc)})
                self._log("operator", error=exc, prompt=sized, reask=reask)
                endpoint_error = exc
                if exc.code in _TRANSIENT:
                    continue
                break
            endpoint_error = None
            record: dict[str, Any] = {"content": reply.content, "tool_calls": [{"name": c.name, "arguments": c.arguments} for c in reply.tool_calls], "finish_reason": reply.finish_reason}
            attempts.append(record)
            try:
                act, intent = self._read(reply, ctx)
            except WireError as exc:
                record["refused"] = exc.to_dict()
                self._log("operator", reply=reply, parse_failure=exc.to_dict(), prompt=sized, reask=reask)
                if candidate is None:
                    candidate = exc.candidate if exc.candidate is not None else (reply.content if reply.content is not None else record["tool_calls"])
                sent = reply.content if not reply.tool_calls else json.dumps(record["tool_calls"])
                messages = messages[:2] + [
                    {"role": "assistant", "content": sent or ""},
                    {"role": "user", "content": f"Refused ({exc.code}): {exc} Reply again with one valid action."},
                ]
                continue
            self._log("operator", reply=reply, prompt=sized, reask=reask)
            self._record(attempts)
            return act, intent, size.quoted
        self._record(attempts)
        if endpoint_error is not None and candidate is None:
            return self._stop(ctx, f"stopped: the LLM endpoint failed ({endpoint_error.code}: {str(endpoint_error)[:200]})")
        # Still malformed: propose it as it is; the gate blocks it and says why.
        return Proposal("the model's reply stayed malformed", candidate if candidate is not None else "", self.last_raw, used_experience=list(size.quoted))

    def _read(self, reply: ChatReply, ctx: OperatorContext) -> tuple[dict[str, Any], str]:
        """(action, intent) from a reply, parsed strictly and checked by the gate's interface
        layer; a ``WireError`` (carrying the parsed action when there was one) otherwise."""
        if reply.tool_calls:
            if len(reply.tool_calls) > 1:
                raise WireError("parse.many_calls", f"{len(reply.tool_calls)} tool calls in one turn; call exactly one")
            act, intent = action_from_tool_call(reply.tool_calls[0].name, reply.tool_calls[0].arguments), (reply.content or "").strip()[:200]
        else:
            act, intent = parse_reply_content(reply.content)
        verdict = gate_mod.check(act, gate_mod.GateContext(ctx.state, ctx.inventory, {}), layers=("interface",))
        if not verdict.allowed:
            exc = WireError(verdict.code or "intf", f"{verdict.message}. {verdict.remedy}", verdict.field)
            exc.candidate = act
            raise exc
        if self.blocked is not None and same_action(act, self.blocked):
            # A block is information: the same action again would meet the same rule.
            exc = WireError("parse.blocked_again", f"that is the action just refused ({(ctx.last_exception or {}).get('code')}): take a way round it "
                            "(the remedy; another beaker: transfer_sample; the spare bottle: swap_bottle; the person at the bench: request_assistance)")
            exc.candidate = act
            raise exc
        return act, intent

    def _log(self, purpose: str, **kw: Any) -> None:
        if self._emit is not None:
            self._emit("llm", llm_event(purpose, **kw))

    def _record(self, attempts: list[dict[str, Any]]) -> None:
        self.turns.append({"attempts": attempts})
        self.last_raw = json.dumps({"attempts": attempts}, default=str)[:8000]

    # ------------------------------------------------------------------ act: one plan

    def _act(self, ctx: OperatorContext) -> Proposal:
        if self.planned:
            return self._proposal("plan executed", action("finish", report="one-shot plan executed"), ctx)
        self.planned = True
        messages = prompt.plan_request(ctx, self.skill_names)
        attempts: list[dict[str, Any]] = []
        plan: list[dict[str, Any]] | None = None
        for _ in range(1 + self.max_retries):
            sized = {"tokens_est": request_tokens(messages), "chars": sum(len(m["content"]) for m in messages), "budget": None, "cut": [], "over_budget": False}
            try:
                reply = self.client.chat(messages, response_format={"type": "json_object"} if self.response_format != "none" else None, max_tokens=max(self.max_tokens, 400), temperature=self.temperature, seed=self.seed)
            except LLMError as exc:
                attempts.append({"error": exc.code, "message": str(exc)})
                self._log("plan", error=exc, prompt=sized, reask=len(attempts) - 1)
                if exc.code in _TRANSIENT:
                    continue
                break
            attempts.append({"content": reply.content})
            try:
                plan = parse_plan(reply.content)
                self._log("plan", reply=reply, prompt=sized, reask=len(attempts) - 1)
                break
            except WireError as exc:
                attempts[-1]["refused"] = exc.to_dict()
                self._log("plan", reply=reply, parse_failure=exc.to_dict(), prompt=sized, reask=len(attempts) - 1)
                messages = messages[:2] + [{"role": "assistant", "content": reply.content or ""}, {"role": "user", "content": f"Refused ({exc.code}): {exc} Reply again with the whole plan."}]
        self._record(attempts)
        if plan is None:
            return self._stop(ctx, "stopped: no usable plan from the model")
        for i, step in enumerate(plan):
            self._enqueue(f"plan step {i + 1}", step, ctx)
        return self._next(ctx)
