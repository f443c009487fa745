"""``labconsole validate``, ``skills`` and ``scene``: what they print, and nothing malformed
crashing ``validate``."""

from __future__ import annotations

import json

import pytest

from labconsole.cli import main

GOOD = [
    '{"action": "grasp", "args": {"object": "tube_acid"}}',
    '{"action": "dispense", "args": {"reagent": "HCl", "mass_g": 1.0}}',
    '{"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}}',
    '{"action": "place", "args": {"location": "home"}}',
    '{"intent": "stir and read", "action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}',
    '{"action": "finish", "args": {"report": "done"}}',
]


def _validate(tmp_path, capsys, lines, *extra):
    path = tmp_path / "protocol.jsonl"
    path.write_text("\n".join(lines) + "\n")
    rc = main(["validate", str(path), "--scenario", "ph", "--json", *extra])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    return rc, out


def test_a_sound_protocol_passes_line_by_line_against_the_predicted_state(tmp_path, capsys):
    rc, out = _validate(tmp_path, capsys, GOOD)
    assert rc == 0 and [v["index"] for v in out] == list(range(len(GOOD)))
    assert all(v["allowed"] for v in out), out
    assert set(out[0]) == {"index", "allowed", "layer", "code", "message"}


def test_each_line_is_judged_in_the_state_the_lines_before_it_leave(tmp_path, capsys):
    lines = [GOOD[0], '{"action": "grasp", "args": {"object": "probe"}}', '{"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}']
    rc, out = _validate(tmp_path, capsys, lines)
    assert rc == 1
    assert [v["code"] for v in out] == [None, "proc.hands_full", "proc.wrong_tool"]


def test_a_blocked_step_inside_a_semantic_skill_blocks_the_line(tmp_path, capsys):
    rc, out = _validate(tmp_path, capsys, ['{"action": "add_reagent", "args": {"reagent": "HCl", "mass_g": 14.0, "target": "beaker"}}'])
    assert (out[0]["allowed"], out[0]["code"]) == (False, "phys.overflow") and "dispense" in out[0]["message"]


MALFORMED = [
    ("", "parse.empty"),
    ("   ", "parse.empty"),
    ("not json", "parse.not_json"),
    ("{", "parse.not_json"),
    ("[1, 2]", "parse.not_object"),
    ('"grasp"', "parse.not_object"),
    ("42", "parse.not_object"),
    ("null", "parse.not_object"),
    ('{"action": "wait", "args": {"duration_s": NaN}}', "parse.non_finite"),
    ('{"action": "wait", "args": {"duration_s": -Infinity}}', "parse.non_finite"),
    ('{"action": "wait", "args": {"duration_s": 1e400}}', "parse.non_finite"),
    ('{"action": "wait", "args": {"duration_s": 123456789012345678901234567890}}', "parse.huge_number"),
    ('{"action": "wait", "args": {"duration_s": 1e30}}', "intf.schema"),
    ('{"action": "wait", "args": {"duration_s": 5}, "action": "finish"}', "parse.duplicate_key"),
    ('{"action": "wait", "args": {"duration_s": "5"}}', "intf.schema"),
    ('{"action": "wait", "args": {"duration_s": true}}', "intf.schema"),
    ('{"action": "wait", "args": {"duration_s": [5]}}', "intf.schema"),
    ('{"action": "wait", "args": {"seconds": 5}}', "intf.schema"),
    ('{"action": "wait", "args": "5"}', "parse.bad_args"),
    ('{"action": 7, "args": {}}', "parse.missing_action"),
    ('{"action": "warp", "args": {}}', "intf.unknown_action"),
    ('{"action": "wait", "args": {"duration_s": 5}, "why": "x"}', "parse.unknown_field"),
    ('{"action": "grasp", "args": {"object": "\\u0000"}}', "intf.unknown_object"),  # the parser makes it U+FFFD
    ('{"action": "finish", "args": {"report": "' + "x" * 3000 + '"}}', "intf.schema"),
    ("\ufeff{}", "parse.not_json"),
    ("[" * 5000 + "]" * 5000, "parse.too_deep"),
    ('{"a":' * 3000 + "1" + "}" * 3000, "parse.too_deep"),
]


def test_nothing_malformed_crashes_validate_and_each_line_says_why(tmp_path, capsys):
    rc, out = _validate(tmp_path, capsys, [line for line, _ in MALFORMED])
    assert rc == 1 and len(out) == len(MALFORMED)
    for (line, code), v in zip(MALFORMED, out):
        assert v["allowed"] is False and v["code"] == code, (line[:60], v)
        assert v["message"]


def test_invalid_utf8_is_a_refused_line_not_a_crash(tmp_path, capsys):
    path = tmp_path / "bad.jsonl"
    path.write_bytes(b'{"action": "observe", "args": {}}\n\xff\xfe{"action"\n')
    rc = main(["validate", str(path), "--json"])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rc == 1 and out[0]["allowed"] and not out[1]["allowed"]


def test_validate_names_an_unknown_scenario_or_a_missing_file(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "missing.jsonl")]) == 2
    path = tmp_path / "p.jsonl"
    path.write_text(GOOD[0])
    assert main(["validate", str(path), "--scenario", "moon"]) == 2
    assert "moon" in capsys.readouterr().err


def test_skills_lists_every_action_with_level_and_schema(capsys):
    assert main(["skills", "--json"]) == 0
    skills = json.loads(capsys.readouterr().out)
    names = {s["name"]: s for s in skills}
    for atomic in ("move_to", "grasp", "place", "dispense", "pour", "stir", "measure", "rinse", "tare", "observe", "wait", "finish"):
        assert names[atomic]["level"] == "atomic" and names[atomic]["schema"]["type"] == "object"
    assert {"dose_calculator", "records", "note"} <= {s["name"] for s in skills if s["level"] == "tool"}
    assert {"add_reagent", "measure_solution"} <= {s["name"] for s in skills if s["level"] == "semantic"}
    assert set(names["pour"]["schema"]["properties"]) == {"target", "mass_g", "kp", "kd", "pre_stop_g", "approach_tilt_rad", "adapt", "drain_s"}


@pytest.mark.parametrize("scenario", ["ph", "pour"])
def test_scene_lists_the_object_ids_of_a_scenario(capsys, scenario):
    assert main(["scene", "--scenario", scenario, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "beaker" in out["objects"] and "probe" in out["objects"]
    assert ("source_beaker" in out["objects"]) == (scenario == "pour")
