"""Strict parsing of model output: what becomes an action and what is refused, with which code."""

from __future__ import annotations

import pytest

from agents.policies.wire import WireError, action_from_tool_call, loads_strict, parse_plan, parse_reply_content


@pytest.mark.parametrize(
    ("text", "code"),
    [
        ('{"action": "wait", "args": {"duration_s": NaN}}', "parse.non_finite"),
        ('{"action": "wait", "args": {"duration_s": Infinity}}', "parse.non_finite"),
        ('{"action": "wait", "args": {"duration_s": -Infinity}}', "parse.non_finite"),
        ('{"action": "wait", "args": {"duration_s": 1e999}}', "parse.non_finite"),
        ('{"action": "wait", "args": {"duration_s": 1' + "0" * 40 + "}}", "parse.huge_number"),
        ('{"action": "wait", "action": "finish", "args": {}}', "parse.duplicate_key"),
        ('{"action": "stir", "args": {"target": "beaker", "target": "tube_acid", "duration_s": 5}}', "parse.duplicate_key"),
        ('{"action": "wait", "args": {"duration_s": 5}', "parse.not_json"),
        ("{'action': 'wait', 'args': {}}", "parse.not_json"),
        ('Sure! {"action": "wait", "args": {"duration_s": 5}}', "parse.not_object"),
        ('{"action": "wait", "args": {"duration_s": 5}} and then stir', "parse.not_object"),
        ('[{"action": "wait"}]', "parse.not_object"),
        ("", "parse.empty"),
        ("   ", "parse.empty"),
        ('{"action": "wait", "args": {"duration_s": 5}, "thought": "hm"}', "parse.unknown_field"),
        ('{"args": {"duration_s": 5}}', "parse.missing_action"),
        ('{"action": "", "args": {}}', "parse.missing_action"),
        ('{"action": "wait", "args": [5]}', "parse.bad_args"),
        ('{"action": "wait", "args": {}, "intent": 3}', "parse.bad_intent"),
    ],
)
def test_malformed_replies_are_refused_with_a_code(text, code):
    with pytest.raises(WireError) as err:
        parse_reply_content(text)
    assert err.value.code == code
    assert str(err.value), "the message is written for the model to fix its reply"


def test_a_well_formed_reply_parses_with_its_intent():
    act, intent = parse_reply_content('{"intent": "let it settle", "action": "wait", "args": {"duration_s": 5}}')
    assert act == {"action": "wait", "args": {"duration_s": 5}} and intent == "let it settle"


def test_one_json_fence_around_the_object_is_accepted():
    act, _ = parse_reply_content('```json\n{"action": "observe", "args": {}}\n```')
    assert act == {"action": "observe", "args": {}}


def test_strings_for_numbers_survive_parsing_but_not_the_interface_check(state, inventory):
    # Parsing keeps types as they are; the policy then runs the gate's interface layer.
    from agents.safety.gate import GateContext, check

    act, _ = parse_reply_content('{"action": "wait", "args": {"duration_s": "5"}}')
    v = check(act, GateContext(state, inventory, {}), layers=("interface",))
    assert (v.allowed, v.code, v.field) == (False, "intf.schema", "args.duration_s")


def test_tool_call_arguments_are_parsed_as_strictly_as_content():
    assert action_from_tool_call("wait", '{"duration_s": 5}') == {"action": "wait", "args": {"duration_s": 5}}
    assert action_from_tool_call("observe", "") == {"action": "observe", "args": {}}
    assert action_from_tool_call("observe", {}) == {"action": "observe", "args": {}}
    with pytest.raises(WireError, match="twice"):
        action_from_tool_call("stir", '{"target": "beaker", "target": "rod"}')
    with pytest.raises(WireError) as err:
        action_from_tool_call("wait", {"duration_s": float("nan")})
    assert err.value.code == "parse.non_finite"
    with pytest.raises(WireError):
        action_from_tool_call("wait", "[1, 2]")


def test_loads_strict_accepts_ordinary_json():
    assert loads_strict('{"a": [1, 2.5, -3e2, true, null, "x"]}') == {"a": [1, 2.5, -300.0, True, None, "x"]}


def test_a_plan_is_a_list_of_strict_actions():
    plan = parse_plan('{"plan": [{"action": "observe", "args": {}}, {"action": "wait", "args": {"duration_s": 2}}]}')
    assert [a["action"] for a in plan] == ["observe", "wait"]
    for bad in ('{"plan": []}', '{"plan": [{"action": "wait", "args": {}, "why": 1}]}', '{"plan": [], "notes": 1}', '{"steps": []}'):
        with pytest.raises(WireError):
            parse_plan(bad)
