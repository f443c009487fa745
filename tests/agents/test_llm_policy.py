"""The LLM policy's protocol against a scripted endpoint (httpx mock transport): tool calls and
JSON mode, strict parsing with bounded re-asks, the gate's verdicts fed back, timeouts, and a
prompt that carries the Supervisor's checkpoint instead of the whole history."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

from agents.goals import Goal
from agents.methods import get_method
from agents.policies.operator import OperatorContext
from agents.policies.llm import LLMPolicy
from agents.policies.llm_client import ChatClient, LLMError


class Script:
    """A fake endpoint that answers from a list and records what it was sent."""

    def __init__(self, *replies: Any):
        self.replies = list(replies)
        self.requests: list[dict[str, Any]] = []

    def __call__(self, request: httpx.Request) -> httpx.Response:
        self.requests.append(json.loads(request.content))
        self.headers = request.headers
        r = self.replies.pop(0)
        if isinstance(r, Exception):
            raise r
        if isinstance(r, httpx.Response):
            return r
        return httpx.Response(200, json=r)


def content(text: str) -> dict[str, Any]:
    return {"choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": text}}]}


def tool_call(name: str, arguments: str) -> dict[str, Any]:
    return {"choices": [{"index": 0, "finish_reason": "tool_calls", "message": {"role": "assistant", "content": None, "tool_calls": [{"id": "c1", "type": "function", "function": {"name": name, "arguments": arguments}}]}}]}


def policy(script: Script, method: str = "inner", **kw: Any) -> LLMPolicy:
    client = ChatClient("http://llm.test/v1", "m", "sk-test", timeout_s=5, http_retries=kw.pop("http_retries", 0), transport=httpx.MockTransport(script))
    p = LLMPolicy(client=client, **kw)
    p.reset(Goal(task="ph", target_ph=5.0), get_method(method))
    return p


def ctx(state, inventory, **kw: Any) -> OperatorContext:
    return OperatorContext(goal=Goal(task="ph", target_ph=5.0), state=state, inventory=inventory, skills=[], **kw)


def test_a_tool_call_becomes_the_proposed_action_with_the_raw_reply(state, inventory):
    script = Script(tool_call("wait", '{"duration_s": 5}'))
    p = policy(script)
    prop = p.propose(ctx(state, inventory))
    assert prop.action == {"action": "wait", "args": {"duration_s": 5}}
    assert "duration_s" in prop.raw
    sent = script.requests[0]
    assert sent["model"] == "m" and sent["tools"] and {t["function"]["name"] for t in sent["tools"]} >= {"grasp", "pour", "dose_calculator", "add_reagent"}
    assert script.headers["authorization"] == "Bearer sk-test"


def test_a_malformed_reply_is_sent_back_with_the_reason_and_asked_again(state, inventory):
    script = Script(content('{"action": "wait", "args": {"duration_s": 5, "duration_s": 9}}'), content('{"action": "wait", "args": {"duration_s": 5}}'))
    p = policy(script, mode="json")
    prop = p.propose(ctx(state, inventory))
    assert prop.action == {"action": "wait", "args": {"duration_s": 5}}
    retry = script.requests[1]["messages"]
    assert retry[-2]["role"] == "assistant" and "duration_s" in retry[-2]["content"]
    assert "parse.duplicate_key" in retry[-1]["content"]
    assert script.requests[1]["response_format"] == {"type": "json_object"}


def test_a_string_for_a_number_is_refused_before_it_costs_a_step(state, inventory):
    script = Script(content('{"action": "wait", "args": {"duration_s": "5"}}'), content('{"action": "wait", "args": {"duration_s": 5}}'))
    prop = policy(script, mode="json").propose(ctx(state, inventory))
    assert prop.action["args"]["duration_s"] == 5
    assert "intf.schema" in script.requests[1]["messages"][-1]["content"]


def test_retries_are_bounded_and_what_stays_malformed_goes_to_the_gate(state, inventory):
    from agents.safety.gate import GateContext, check
    from tests.agents.conftest import LIMITS

    script = Script(*[content("I would wait a bit.")] * 3)
    p = policy(script, mode="json", max_retries=2)
    prop = p.propose(ctx(state, inventory))
    assert len(script.requests) == 3
    verdict = check(prop.action, GateContext(state, inventory, LIMITS))
    assert not verdict.allowed and verdict.code == "intf.malformed"
    assert len(json.loads(prop.raw)["attempts"]) == 3


def test_a_server_without_tools_is_used_in_json_mode(state, inventory):
    refusal = httpx.Response(400, json={"error": {"message": "tools are not supported by this model"}})
    script = Script(refusal, content('{"action": "observe", "args": {}}'), content('{"action": "observe", "args": {}}'))
    p = policy(script)
    assert p.propose(ctx(state, inventory)).action == {"action": "observe", "args": {}}
    assert "tools" in script.requests[0] and "tools" not in script.requests[1]
    p.propose(ctx(state, inventory))
    assert "tools" not in script.requests[2], "once refused, tools are not offered again"


def test_a_text_reply_to_a_tools_request_is_read_as_json(state, inventory):
    script = Script(content('{"action": "observe", "args": {}}'))
    assert policy(script).propose(ctx(state, inventory)).action == {"action": "observe", "args": {}}


def test_a_timeout_is_retried_then_the_trial_stops_honestly(state, inventory):
    script = Script(httpx.ReadTimeout("slow"), httpx.ReadTimeout("slow"), httpx.ReadTimeout("slow"))
    prop = policy(script, mode="json", max_retries=2).propose(ctx(state, inventory))
    assert prop.action["action"] == "finish" and "llm.timeout" in prop.action["args"]["report"]


def test_the_client_retries_a_5xx_and_raises_a_coded_error_on_a_bad_body():
    script = Script(httpx.Response(503, text="busy"), content("{}"))
    client = ChatClient("http://llm.test/v1", "m", "", http_retries=1, transport=httpx.MockTransport(script))
    assert client.chat([{"role": "user", "content": "hi"}]).content == "{}"
    assert "authorization" not in script.headers
    bad = ChatClient("http://llm.test/v1", "m", "", http_retries=0, transport=httpx.MockTransport(Script({"nothing": 1})))
    with pytest.raises(LLMError) as err:
        bad.chat([{"role": "user", "content": "hi"}])
    assert err.value.code == "llm.bad_response"


def test_a_gate_block_goes_back_to_the_model_in_the_next_prompt(state, inventory):
    script = Script(content('{"action": "observe", "args": {}}'))
    exc = {"source": "gate", "layer": "procedural", "code": "proc.hands_full", "field": "args.object", "message": "already holding tube_acid", "remedy": "place tube_acid first"}
    policy(script, mode="json").propose(ctx(state, inventory, last_exception=exc))
    user = script.requests[0]["messages"][-1]["content"]
    assert "proc.hands_full" in user and "place tube_acid first" in user


def test_a_semantic_skill_is_proposed_as_its_atomic_steps(state, inventory):
    script = Script(tool_call("add_reagent", '{"reagent": "HCl", "mass_g": 0.5, "target": "beaker"}'))
    p = policy(script)
    c = ctx(state, inventory)
    steps = [p.propose(c).action for _ in range(4)]
    assert [s["action"] for s in steps] == ["grasp", "dispense", "pour", "place"]
    assert steps[0]["args"]["at"] == state.E["tube_acid"].pose[:3], "grasp is grounded in the observed pose"
    assert len(script.requests) == 1, "the expansion runs without asking the model again"


def test_a_refusal_drops_the_rest_of_an_expanded_skill(state, inventory):
    script = Script(tool_call("add_reagent", '{"reagent": "HCl", "mass_g": 0.5, "target": "beaker"}'), tool_call("observe", "{}"))
    p = policy(script)
    p.propose(ctx(state, inventory))
    exc = {"source": "gate", "layer": "physical", "code": "phys.unlocated", "message": "x", "remedy": "observe {}"}
    assert p.propose(ctx(state, inventory, last_exception=exc)).action == {"action": "observe", "args": {}}


def test_too_many_refusals_in_a_row_stop_the_trial_empty_handed(state, inventory):
    p = policy(Script(), max_blocks=2)
    exc = {"source": "gate", "layer": "procedural", "code": "proc.unstirred", "message": "x", "remedy": "y"}
    state.A.holding = "probe"
    p.refusals = 2
    first = p.propose(ctx(state, inventory, last_exception=exc))
    assert first.action == {"action": "place", "args": {"location": "home"}}
    state.A.holding = None
    assert p.propose(ctx(state, inventory)).action["action"] == "finish"


def test_the_prompt_carries_the_checkpoint_not_the_whole_history(state, inventory):
    history = [{"step": i, "action": {"action": "wait", "args": {"duration_s": i}}, "ok": True, "feedback": {}} for i in range(1, 31)]
    checkpoint = {"step": 27, "summary": "step 27: 2 additions (0.5 g HCl); readings: pH 7.3 -> pH 6.1", "progress": 0.5}
    script = Script(content('{"action": "observe", "args": {}}'))
    policy(script, mode="json").propose(ctx(state, inventory, history=history, checkpoint=checkpoint))
    user = script.requests[0]["messages"][-1]["content"]
    assert "step 27: 2 additions" in user
    assert '"duration_s":28' in user and '"duration_s":30' in user
    assert '"duration_s":12}' not in user and '"duration_s":27}' not in user


def test_react_sees_raw_observations_and_no_structured_state(state, inventory):
    history = [{"step": 1, "action": {"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}, "ok": True, "feedback": {"ph": 7.31}}]
    script = Script(content('{"action": "observe", "args": {}}'))
    policy(script, method="react", mode="json").propose(ctx(state, inventory, history=history, structured_state=False))
    user = script.requests[0]["messages"][-1]["content"]
    assert "7.31" in user and "State:" not in user


def test_act_asks_once_for_a_whole_plan_and_runs_it_without_replanning(state, inventory):
    plan = {"plan": [{"action": "observe", "args": {}}, {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph"]}}]}
    script = Script(content(json.dumps(plan)))
    p = policy(script, method="act")
    names = [p.propose(ctx(state, inventory)).action["action"] for _ in range(9)]
    assert names == ["observe", "grasp", "stir", "place", "grasp", "measure", "rinse", "place", "finish"]
    assert len(script.requests) == 1


def test_schema_constrained_json_mode_sends_the_action_schema(state, inventory):
    script = Script(content('{"action": "observe", "args": {}}'))
    policy(script, mode="json", response_format="json_schema", skills=["observe", "wait"]).propose(ctx(state, inventory))
    fmt = script.requests[0]["response_format"]
    assert fmt["type"] == "json_schema"
    consts = {v["properties"]["action"]["const"] for v in fmt["json_schema"]["schema"]["oneOf"]}
    assert consts == {"observe", "wait", "finish"}


def test_settings_come_from_the_environment_when_not_given(monkeypatch):
    monkeypatch.setenv("LABCONSOLE_LLM_BASE_URL", "http://10.0.0.9:9000/v1/")
    monkeypatch.setenv("LABCONSOLE_LLM_MODEL", "qwen")
    monkeypatch.setenv("LABCONSOLE_LLM_API_KEY", "k")
    c = ChatClient()
    assert (c.base_url, c.model) == ("http://10.0.0.9:9000/v1", "qwen")
