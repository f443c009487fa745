"""The ALFWorld adapter plays stored games, and the agent's side sees only what a player sees."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import fields

from sim.alfworld import TextStep


def test_the_adapter_plays_a_stored_game_to_a_win(unseen_world):
    gid = unseen_world.game_ids()[0]
    # The walkthrough is read here, on the test's side of the wall, to drive the world.
    walkthrough = json.loads(unseen_world._catalogue.path_of(gid).read_text())["walkthrough"]
    view = unseen_world.reset(gid)
    assert "Your task is to:" in view.text and "go to desk 1" in view.admissible
    assert not view.won
    for command in walkthrough:
        view = unseen_world.step(command)
    assert view.won and view.done


def test_the_world_infers_the_inventory_from_what_the_player_did(unseen_world):
    gid = unseen_world.game_ids()[0]  # examine the alarmclock with the desklamp
    unseen_world.reset(gid)
    unseen_world.step("go to desk 2")
    view = unseen_world.step("take alarmclock 1 from desk 2")
    assert view.inventory == ("alarmclock 1",)
    view = unseen_world.step("move alarmclock 1 to desk 2")
    assert view.inventory == ()


def test_a_view_carries_only_what_a_player_sees(unseen_world):
    assert {f.name for f in fields(TextStep)} == {"text", "admissible", "inventory", "won", "done"}
    gid = unseen_world.game_ids()[3]
    view = unseen_world.reset(gid)
    walkthrough = json.loads(unseen_world._catalogue.path_of(gid).read_text())["walkthrough"]
    blob = json.dumps(view.__dict__)
    assert "(:objects" not in blob and "pddl" not in blob.lower() and "walkthrough" not in blob
    assert " | ".join(walkthrough) not in blob


def test_the_engine_is_never_asked_for_facts_walkthrough_or_policy_commands(unseen_world):
    unseen_world.reset(unseen_world.game_ids()[0])
    infos = unseen_world._env.request_infos
    assert infos.won and infos.admissible_commands
    assert not infos.facts and not infos.policy_commands and not infos.extras


def test_game_ids_are_opaque(unseen_world):
    for gid in unseen_world.game_ids()[:20]:
        assert gid.startswith("g-") and len(gid) == 14
        assert not any(word in gid for word in ("pick", "look", "heat", "cool", "clean", "trial"))


def test_the_agent_package_never_loads_the_game_engine_or_sim():
    code = (
        "import sys\n"
        "import agents.household.episode, agents.household.llm, agents.household.experience\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('sim', 'textworld', 'alfworld', 'fast_downward', 'recordings', 'labconsole'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_nothing_the_agent_emits_carries_the_games_pddl_or_walkthrough(unseen_world):
    from agents.household.episode import HouseholdEpisode, PlannerPolicy
    from agents.household.methods import get_household_method

    gid = unseen_world.game_ids()[5]
    game = json.loads(unseen_world._catalogue.path_of(gid).read_text())
    events: list[dict] = []
    HouseholdEpisode(unseen_world, PlannerPolicy(), get_household_method("react"), subscribers=[events.append]).run(gid)
    blob = json.dumps(events)
    assert "(:objects" not in blob and "(:init" not in blob and "walkthrough" not in blob
    assert game["pddl_problem"][:200] not in blob
    assert not any("policy_commands" in e["data"] for e in events)
