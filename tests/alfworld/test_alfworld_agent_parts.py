"""The household agent's own parts, without a game engine: goal parsing, notes, the gate's
rules on near cases, the offline player on a scripted room, strict reply parsing."""

from __future__ import annotations

import pytest

from agents.household.episode import HouseholdEpisode
from agents.household.gate import CommandGate
from agents.household.goal import GoalParseError, parse_goal
from agents.household.llm import ReplyError, parse_reply
from agents.household.methods import get_household_method
from agents.household.player import HouseholdPlayer, SearchAdvice, search_order
from agents.household.policy import PlannerPolicy
from agents.household.state import TextState, parse_items
from agents.policies.llm_client import ToolCall


@pytest.mark.parametrize("sentence, task_type, obj, target", [
    ("put some spraybottle on toilet", "pick_and_place", "spraybottle", "toilet"),
    ("put a pencil in shelf", "pick_and_place", "pencil", "shelf"),
    ("put a clean lettuce in diningtable", "clean", "lettuce", "diningtable"),
    ("clean some bowl and put it in cabinet", "clean", "bowl", "cabinet"),
    ("put a hot apple in fridge", "heat", "apple", "fridge"),
    ("heat some egg and put it in countertop", "heat", "egg", "countertop"),
    ("put a cool mug in coffeemachine", "cool", "mug", "coffeemachine"),
    ("cool some potato and put it in microwave", "cool", "potato", "microwave"),
    ("put two cellphone in sofa", "pick_two", "cellphone", "sofa"),
    ("find two pencil and put them in shelf", "pick_two", "pencil", "shelf"),
    ("look at bowl under the desklamp", "look_at_obj_in_light", "bowl", "desklamp"),
    ("examine the alarmclock with the desklamp", "look_at_obj_in_light", "alarmclock", "desklamp"),
])
def test_goal_templates_parse_to_task_type_object_and_target(sentence, task_type, obj, target):
    g = parse_goal(f"-= Welcome =-\n\nYou are in the middle of a room.\n\nYour task is to: {sentence}.")
    assert (g.task_type, g.obj, g.target) == (task_type, obj, target)


def test_an_unknown_task_sentence_is_a_clear_error():
    with pytest.raises(GoalParseError, match="matches none"):
        parse_goal("Your task is to: juggle three apples.")


def test_item_listings_parse_with_commas_and_the_final_and():
    assert parse_items("a cabinet 4, a cabinet 3, and a toaster 1") == ["cabinet 4", "cabinet 3", "toaster 1"]
    assert parse_items("a creditcard 1, and a pen 2") == ["creditcard 1", "pen 2"]
    assert parse_items("nothing") == []


def _state(location="countertop 1", holding=None, admissible=()):
    s = TextState(receptacles=["countertop 1", "cabinet 1", "microwave 1", "coffeemachine 1"], location=location)
    s.inventory = [holding] if holding else []
    s.admissible = tuple(admissible)
    return s


HEAT = parse_goal("Your task is to: heat some mug and put it in coffeemachine.")
LOOK = parse_goal("Your task is to: look at bowl under the desklamp.")


def test_gate_blocks_take_while_holding_and_names_the_remedy():
    v = CommandGate(HEAT).check(_state(holding="apple 1", admissible=["take mug 1 from countertop 1"]), "take mug 1 from countertop 1")
    assert (v.allowed, v.layer, v.code) == (False, "procedural", "proc.hands_full")
    assert v.remedy == "move apple 1 to countertop 1 first"


def test_gate_allows_take_with_empty_hands():
    v = CommandGate(HEAT).check(_state(admissible=["take mug 1 from countertop 1"]), "take mug 1 from countertop 1")
    assert v.allowed


def test_gate_blocks_placing_before_the_transform_and_allows_it_after():
    s = _state(location="coffeemachine 1", holding="mug 1", admissible=["move mug 1 to coffeemachine 1"])
    v = CommandGate(HEAT).check(s, "move mug 1 to coffeemachine 1")
    assert (v.allowed, v.code) == (False, "proc.place_before_transform")
    s.transformed["mug 1"] = "heat"
    assert CommandGate(HEAT).check(s, "move mug 1 to coffeemachine 1").allowed


def test_gate_blocks_heating_an_object_not_held():
    s = _state(location="microwave 1", holding="apple 1", admissible=["heat apple 1 with microwave 1", "heat mug 1 with microwave 1"])
    assert CommandGate(HEAT).check(s, "heat mug 1 with microwave 1").code == "proc.not_holding"
    assert CommandGate(HEAT).check(s, "heat apple 1 with microwave 1").allowed


def test_gate_blocks_the_lamp_without_the_object_in_hand():
    s = _state(location="desk 1", admissible=["use desklamp 1"])
    assert CommandGate(LOOK).check(s, "use desklamp 1").code == "proc.lamp_without_object"
    s.inventory = ["bowl 1"]
    assert CommandGate(LOOK).check(s, "use desklamp 1").allowed


def test_gate_interface_layer_blocks_a_command_that_is_not_admissible_with_the_closest_ones():
    v = CommandGate(HEAT).check(_state(admissible=["go to cabinet 1", "go to microwave 1"]), "go to cabinet 7")
    assert (v.allowed, v.layer, v.code) == (False, "interface", "intf.not_admissible")
    assert "go to cabinet 1" in v.remedy


def test_gate_blocks_walking_to_where_the_agent_stands():
    v = CommandGate(HEAT).check(_state(admissible=["go to countertop 1"]), "go to countertop 1")
    assert v.code == "proc.already_here"


def test_search_order_is_the_rooms_order_without_advice_and_the_advised_types_first_with_it():
    s = TextState(receptacles=["cabinet 2", "cabinet 1", "countertop 1", "drawer 1", "sinkbasin 1"])
    assert search_order(s, "mug", None) == s.receptacles
    advice = SearchAdvice(order={"mug": ["countertop", "drawer"]})
    assert search_order(s, "mug", advice) == ["countertop 1", "drawer 1", "cabinet 2", "cabinet 1", "sinkbasin 1"]


def test_the_player_wins_the_scripted_heat_task_by_searching_heating_and_placing(scripted_room):
    ep = HouseholdEpisode(scripted_room, PlannerPolicy(), get_household_method("react"), max_steps=20)
    result = ep.run("g-scripted")
    assert result.won and result.gate_intercepts == 0
    assert result.steps == 9  # cabinet 2 (open), cabinet 1 (open), take, microwave, heat, coffeemachine, move


def test_advice_shortens_the_search_in_the_scripted_room(scripted_room):
    player = HouseholdPlayer(HEAT, SearchAdvice(order={"mug": ["countertop"]}))
    s = TextState()
    view = scripted_room.reset("g")
    s.start(view.text, view.admissible)
    assert player.propose(s).command == "go to countertop 1"
    assert HouseholdPlayer(HEAT).propose(s).command == "go to cabinet 2"


def test_reply_parsing_accepts_one_json_object_or_one_act_call_and_nothing_else():
    assert parse_reply('{"thought": "find it", "command": "Go to  cabinet 1"}', [], True) == ("find it", "go to cabinet 1")
    assert parse_reply(None, [ToolCall("c1", "act", '{"command": "look"}')], True) == ("", "look")
    for bad in ['go to cabinet 1', '{"command": ""}', '{"cmd": "look"}', '["look"]', '{"command": "look", "x": 1}']:
        with pytest.raises(ReplyError):
            parse_reply(bad, [], True)
    with pytest.raises(ReplyError):
        parse_reply(None, [ToolCall("a", "act", "{}"), ToolCall("b", "act", "{}")], True)
