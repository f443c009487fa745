"""The console's parts that need no terminal: pacing, series, settings, rules, model, camera."""

from __future__ import annotations

import re
import threading
from pathlib import Path

import numpy as np
import pytest

from agents.safety.approval import DEFAULT_RULES, ApprovalPolicy, ApprovalRule, evaluate_rules
from labconsole.app.camera import fit, half_block_lines
from labconsole.app.example_queries import EXAMPLE_QUERIES
from labconsole.runtime.live import suggest_rule
from labconsole.app.messages import CameraFrame, LabEvent, SensorsUpdated
from labconsole.app.model import TrialModel, fold
from labconsole.runtime.pacing import LabPacer, parse_speed, speed_label
from labconsole.runtime.preview import Prediction
from labconsole.app.screens.edit import parse_action
from labconsole.app.screens.new_trial import build_spec
from labconsole.app.screens.rule_editor import rule_from_fields
from labconsole.runtime.series import SensorSeries, SeriesSnapshot
from labconsole.app.settings import SettingsError, load_settings

REPO = Path(__file__).resolve().parents[2]


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class AdvancingEvent(threading.Event):
    """An interrupt whose wait() advances the fake clock instead of sleeping."""

    def __init__(self, clock: FakeClock) -> None:
        super().__init__()
        self.clock, self.waits = clock, []

    def wait(self, timeout=None):  # type: ignore[override]
        self.waits.append(timeout)
        self.clock.now += timeout or 0.0
        return False


# ---------------------------------------------------------------------------------------- pacing

def test_pacer_at_100x_makes_ten_lab_seconds_take_a_tenth_of_a_wall_second():
    clock = FakeClock()
    pacer = LabPacer(100.0, interrupt=AdvancingEvent(clock), clock=clock)
    pacer.wait_for(0.0)
    slept = pacer.wait_for(10.0)
    assert slept == pytest.approx(0.1)


def test_pacer_at_max_speed_never_sleeps():
    clock = FakeClock()
    interrupt = AdvancingEvent(clock)
    pacer = LabPacer(None, interrupt=interrupt, clock=clock)
    for t in (0.0, 100.0, 1000.0):
        assert pacer.wait_for(t) == 0.0
    assert interrupt.waits == []


def test_pacer_does_not_rush_to_catch_up_after_a_person_took_a_minute():
    clock = FakeClock()
    interrupt = AdvancingEvent(clock)
    pacer = LabPacer(10.0, interrupt=interrupt, clock=clock)
    pacer.wait_for(0.0)
    clock.now += 60.0  # waiting for an approval
    assert pacer.wait_for(5.0) == 0.0  # behind schedule: re-anchored here
    assert pacer.wait_for(15.0) == pytest.approx(1.0)  # then 10 lab s take 1 wall s again


def test_stop_cuts_a_pacing_sleep_short():
    stop = threading.Event()
    pacer = LabPacer(0.001, interrupt=stop)
    pacer.wait_for(0.0)
    stop.set()
    assert pacer.wait_for(100.0) < 0.5


@pytest.mark.parametrize("text,value", [("max", None), ("100x", 100.0), ("2.5", 2.5), (10, 10.0), (" MAX ", None)])
def test_speeds_parse_from_what_people_type(text, value):
    assert parse_speed(text) == value
    assert speed_label(value) == ("max" if value is None else f"{value:g}x")


@pytest.mark.parametrize("text", ["fast", "0", "-3x"])
def test_bad_speeds_are_refused_with_advice(text):
    with pytest.raises(ValueError, match="speed"):
        parse_speed(text)


# ---------------------------------------------------------------------------------------- series and messages

def _sensor(t: float, balance: float, ph: float | None = None) -> dict:
    return {"type": "sensor", "seq": 0, "step": 0, "t_lab": t, "t_wall": 0.0, "data": {"balance_g": balance, "balance_stable": True, "ph": ph, "ec_us_cm": None}}


def test_series_keeps_every_reading_and_the_settled_measurement():
    s = SensorSeries()
    s.observe(_sensor(0.0, 0.0))
    s.observe(_sensor(5.0, 0.37, 6.9))
    s.observe({"type": "dispatch", "t_lab": 30.0, "data": {"ok": True, "action": {"action": "measure"}, "feedback": {"ph": 6.63, "ec_us_cm": 229.0}}})
    snap = s.snapshot()
    assert snap.points["balance_g"] == [(0.0, 0.0), (5.0, 0.37)]
    assert snap.points["ph"] == [(5.0, 6.9), (30.0, 6.63)]
    assert snap.latest("ec_us_cm") == 229.0


def test_a_flood_of_sensor_updates_collapses_to_the_latest_one():
    older, newer = SensorsUpdated(SeriesSnapshot(), 1.0), SensorsUpdated(SeriesSnapshot(), 2.0)
    assert older.can_replace(newer)
    assert LabEvent(_sensor(0.0, 0.0)).can_replace(LabEvent(_sensor(1.0, 0.1)))
    assert CameraFrame(None, 0.0, 1).can_replace(CameraFrame(None, 1.0, 2))


def test_no_event_other_than_a_sensor_reading_is_ever_dropped():
    dispatch = {"type": "dispatch", "seq": 1, "step": 1, "t_lab": 1.0, "t_wall": 0.0, "data": {}}
    assert not LabEvent(dispatch).can_replace(LabEvent(dispatch))
    assert not LabEvent(_sensor(0.0, 0.0)).can_replace(LabEvent(dispatch))


# ---------------------------------------------------------------------------------------- model

def test_the_model_folds_a_recorded_trial_into_what_the_panes_show(scripted_events):
    model = fold(scripted_events)
    assert model.start["goal"]["target_ph"] == 5.0
    assert model.proposal["action"]["action"] == "dispense"
    assert model.state["A"]["holding"] == "tube_acid"
    blocks = [g for g in model.gate if g.kind == "verdict" and not g.data["allowed"]]
    assert [b.data["code"] for b in blocks] == ["proc.nothing_held"]
    assert model.experience and {e["kind"] for e in model.experience} <= {"skill", "strategy", "safety"}
    assert model.camera is not None and model.series.snapshot().points["ph"]


def test_folding_in_two_halves_equals_folding_at_once(scripted_events):
    half = len(scripted_events) // 2
    model = TrialModel()
    for e in scripted_events[:half]:
        model.apply(e)
    for e in scripted_events[half:]:
        model.apply(e)
    whole = fold(scripted_events)
    assert (model.state, model.proposal, model.gate, model.log) == (whole.state, whole.proposal, whole.gate, whole.log)


# ---------------------------------------------------------------------------------------- approval rules

def test_an_allow_rule_over_the_default_ask_rule_decides_pours_up_to_its_limit():
    like = ApprovalRule("like-1", "allow", "pour", arg="mass_g", max_value=0.5, over=("ask-pour",))
    policy = ApprovalPolicy("risky", rules=[like, *DEFAULT_RULES])
    small = {"action": "pour", "args": {"target": "beaker", "mass_g": 0.4}}
    large = {"action": "pour", "args": {"target": "beaker", "mass_g": 0.6}}
    assert policy.route(small) == ("allow", "rule:like-1")
    assert policy.route(large) == ("ask", "rule:ask-pour")


def test_without_over_an_allow_rule_never_beats_an_ask_rule():
    like = ApprovalRule("like-1", "allow", "pour", arg="mass_g", max_value=0.5)
    assert evaluate_rules({"action": "pour", "args": {"mass_g": 0.1}}, [like, *DEFAULT_RULES]).id == "ask-pour"


def test_no_allow_rule_overrides_a_deny():
    deny = ApprovalRule("deny-pour", "deny", "pour")
    like = ApprovalRule("like-1", "allow", "pour", over=("deny-pour",))
    assert evaluate_rules({"action": "pour", "args": {"mass_g": 0.1}}, [deny, like]).id == "deny-pour"


def test_approve_like_this_suggests_the_same_action_limited_to_this_amount():
    rule = suggest_rule({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 0.469}}, list(DEFAULT_RULES), 1)
    assert (rule.id, rule.effect, rule.action, rule.arg, rule.max_value, rule.over) == ("like-1", "allow", "dispense", "mass_g", 0.469, ("ask-dispense",))
    assert rule.describe() == "allow dispense with mass_g <= 0.469 (over ask-dispense)"


def test_the_rule_editor_names_the_field_to_fix():
    assert rule_from_fields("r", "allow", "pour", "mass_g", "0.5", "", "ask-pour, x").over == ("ask-pour", "x")
    with pytest.raises(ValueError, match="at most"):
        rule_from_fields("r", "allow", "pour", "mass_g", "half", "", "")
    with pytest.raises(ValueError, match="argument"):
        rule_from_fields("r", "allow", "pour", "", "0.5", "", "")
    with pytest.raises(ValueError, match="id"):
        rule_from_fields(" ", "allow", "pour", "", "", "", "")


# ---------------------------------------------------------------------------------------- dialogs' parsing

def test_an_edited_action_must_be_a_known_action_object():
    assert parse_action('{"action": "wait", "args": {"duration_s": 2}}') == {"action": "wait", "args": {"duration_s": 2}}
    assert parse_action('{"action": "observe"}') == {"action": "observe", "args": {}}
    for bad, why in (("{", "not valid JSON"), ("[1]", "an action is an object"), ('{"action": "fly"}', "unknown action")):
        with pytest.raises(ValueError, match=why):
            parse_action(bad)


def test_the_new_trial_dialog_builds_specs_the_way_the_cli_does():
    spec = build_spec({"task": "phec", "target": "6.5", "target_ec": "320", "method": "inner", "policy": "planner", "seed": "4", "max_steps": "30"})
    assert (spec.goal.task, spec.goal.target_ph, spec.goal.target_ec_us_cm, spec.method, spec.seed, spec.max_steps) == ("phec", 6.5, 320.0, "inner", 4, 30)
    llm = build_spec({"task": "ph", "policy": "llm", "llm_base_url": "http://x/v1", "llm_model": "m"})
    assert llm.llm["base_url"] == "http://x/v1" and llm.llm["model"] == "m"
    with pytest.raises(ValueError, match="seed"):
        build_spec({"task": "ph", "seed": "one"})


# ---------------------------------------------------------------------------------------- settings and keys

def test_settings_come_from_the_config_file_the_keymap_file_and_the_environment(tmp_path):
    (tmp_path / "config.toml").write_text('theme = "labevolver-light"\ncamera = false\n[keymap]\n"approval.veto" = "n"\n')
    (tmp_path / "keymap.toml").write_text('"approval.approve" = "y"\n')
    env = {"LABCONSOLE_CONFIG": str(tmp_path / "config.toml"), "LABCONSOLE_KEYMAP": str(tmp_path / "keymap.toml"), "LABCONSOLE_SPEED": "100x"}
    s = load_settings(env)
    assert (s.theme, s.camera, s.speed_value) == ("labevolver-light", False, 100.0)
    assert s.keymap == {"approval.veto": "n", "approval.approve": "y"}


def test_a_broken_settings_file_is_named_in_the_error(tmp_path):
    (tmp_path / "config.toml").write_text("theme = \n")
    with pytest.raises(SettingsError, match="config.toml"):
        load_settings({"LABCONSOLE_CONFIG": str(tmp_path / "config.toml"), "LABCONSOLE_KEYMAP": str(tmp_path / "none.toml")})
    (tmp_path / "config.toml").write_text('speed = "warp"\n')
    with pytest.raises(SettingsError, match="speed"):
        load_settings({"LABCONSOLE_CONFIG": str(tmp_path / "config.toml"), "LABCONSOLE_KEYMAP": str(tmp_path / "none.toml")})


def test_every_binding_has_a_unique_stable_id_and_a_tooltip():
    from labconsole.app.app import LabConsoleApp
    from labconsole.app.keys import key_rows

    rows = key_rows(LabConsoleApp.binding_sources())
    ids = [r.id for r in rows]
    assert len(ids) == len(set(ids)), "binding ids must be unique"
    assert all(re.fullmatch(r"[a-z_]+\.[a-z_]+", i) for i in ids)
    assert all(r.tooltip for r in rows), [r.id for r in rows if not r.tooltip]
    contract = {r.id: r.keys for r in rows if r.id in ("approval.approve", "approval.veto", "approval.edit", "app.quit")}
    assert contract == {"approval.approve": "a", "approval.veto": "v", "approval.edit": "e", "app.quit": "q"}


def test_docs_list_every_binding_id():
    from labconsole.app.app import LabConsoleApp
    from labconsole.app.keys import key_rows

    doc = (REPO / "docs" / "console.md").read_text()
    missing = [r.id for r in key_rows(LabConsoleApp.binding_sources()) if f"`{r.id}`" not in doc]
    assert not missing, f"docs/console.md does not list: {missing}"


def test_the_saved_queries_are_the_ones_docs_memory_md_explains():
    doc = " ".join((REPO / "docs" / "memory.md").read_text().split())
    for title, sql in EXAMPLE_QUERIES:
        assert " ".join(sql.split()) in doc, title


# ---------------------------------------------------------------------------------------- camera and preview

def test_half_blocks_draw_two_pixel_rows_per_terminal_row():
    rgb = np.zeros((4, 3, 3), np.uint8)
    rgb[0] = (255, 0, 0)  # top row red
    rgb[1] = (0, 0, 255)  # second row blue
    lines = half_block_lines(rgb)
    assert len(lines) == 2 and len(lines[0]) == 3
    seg = lines[0][0]
    # colours are quantised to 5 bits a channel
    assert seg.text == "▀" and seg.style.color.triplet == (248, 0, 0) and seg.style.bgcolor.triplet == (0, 0, 248)


def test_a_frame_is_fitted_inside_the_panel_keeping_its_aspect():
    out = fit(np.zeros((480, 640, 3), np.uint8), 40, 10)
    assert out.shape[1] <= 40 and out.shape[0] <= 20 and out.shape[0] % 2 == 0
    assert abs(out.shape[1] / out.shape[0] - 640 / 480) < 0.2


def test_a_prediction_reports_readings_before_and_after_and_what_is_held():
    p = Prediction({"action": "grasp", "args": {}}, True, None, "ok", 3.6, {"balance_g": 50.0, "holding": None}, {"balance_g": 50.0, "holding": "tube_acid"}, {"grasped": "tube_acid"})
    rows = dict(p.lines())
    assert rows["outcome"] == "ok after 3.6 s lab time"
    assert rows["holding"] == "None -> tube_acid" and rows["balance_g"].startswith("50.000 -> 50.000 g")


# ---------------------------------------------------------------------------------------- CLI

def test_replay_of_a_missing_file_says_so_and_fails(capsys, tmp_path):
    from labconsole.cli import main

    assert main(["replay", str(tmp_path / "absent.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err
