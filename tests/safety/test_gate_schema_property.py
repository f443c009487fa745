"""The gate never allows an action that violates its LabSkill JSON schema (hypothesis, with
arguments drawn from each skill's schema and from arbitrary JSON)."""

from __future__ import annotations

import jsonschema
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis_jsonschema import from_schema

from agents.safety.gate import GateContext, check
from agents.skills.labskill import ALL_SKILLS
from agents.state import LabState
from tests.agents.conftest import INVENTORY, LIMITS

INV = {i["id"]: i for i in INVENTORY}
CTX = GateContext(LabState(), INV, LIMITS)

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=10), children, max_size=4),
    max_leaves=20,
)
names = st.sampled_from(sorted(ALL_SKILLS))
arg_keys = st.sampled_from(sorted({k for s in ALL_SKILLS.values() for k in s.args_schema["properties"]} | {"x", "seconds"}))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=names, args=st.dictionaries(arg_keys, json_values, max_size=5))
def test_the_gate_never_allows_arguments_that_violate_the_schema(name: str, args: dict) -> None:
    verdict = check({"action": name, "args": args}, CTX)
    if verdict.allowed:
        jsonschema.validate(args, ALL_SKILLS[name].args_schema)


@st.composite
def schema_args(draw):
    # hypothesis-jsonschema draws each property from its schema; the object is assembled here
    # (its own object strategy needs a hypothesis internal that newer releases dropped).
    name = draw(names)
    schema = ALL_SKILLS[name].args_schema
    required = set(schema.get("required", []))
    args = {}
    for key, prop in schema["properties"].items():
        if key in required or draw(st.booleans()):
            args[key] = draw(from_schema(prop))
    return name, args


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(drawn=schema_args(), extra=st.sampled_from(["extra", "mass_kg", "why"]))
def test_valid_arguments_never_fail_the_schema_rule_and_one_unknown_field_always_does(drawn, extra: str) -> None:
    name, args = drawn
    verdict = check({"action": name, "args": args}, CTX)
    assert verdict.code != "intf.schema", verdict
    bad = check({"action": name, "args": {**args, extra: 1}}, CTX)
    assert not bad.allowed and bad.layer == "interface", bad
