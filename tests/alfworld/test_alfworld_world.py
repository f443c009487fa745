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
        "import agents.household.episode, agents.household.llm, agents.household.experience, agents.household.outer\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('sim', 'textworld', 'alfworld', 'fast_downward', 'recordings', 'labconsole'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_nothing_the_agent_emits_carries_the_games_pddl_or_walkthrough(unseen_world):
    from agents.household.episode import HouseholdEpisode
    from agents.household.methods import get_household_method
    from agents.household.policy import PlannerPolicy

    gid = unseen_world.game_ids()[5]
    game = json.loads(unseen_world._catalogue.path_of(gid).read_text())
    events: list[dict] = []
    HouseholdEpisode(unseen_world, PlannerPolicy(), get_household_method("react"), subscribers=[events.append]).run(gid)
    blob = json.dumps(events)
    assert "(:objects" not in blob and "(:init" not in blob and "walkthrough" not in blob
    assert game["pddl_problem"][:200] not in blob
    assert not any("policy_commands" in e["data"] for e in events)


_PLAY = """
import json, sys
from sim.alfworld import open_world
world = open_world("valid_unseen")
out = []
for gid in world.game_ids()[:3]:
    # The walkthrough (plus commands that fail) drives the world; only the texts are compared.
    cmds = json.loads(world._catalogue.path_of(gid).read_text())["walkthrough"]
    view = world.reset(gid)
    out.append([view.text, list(view.admissible)])
    for c in ["look", "inventory", "take nothing 1 from nowhere 2", *cmds]:
        view = world.step(c)
        out.append([view.text, list(view.admissible), view.won])
world.close()
sys.stdout.write(json.dumps(out))
"""


def test_the_cached_text_generation_and_translation_write_the_same_words_as_textworld(games_root, tmp_path):
    import os

    def play(**env: str) -> list:
        run = subprocess.run([sys.executable, "-c", _PLAY], capture_output=True, text=True, timeout=600,
                             env={**os.environ, "ALFWORLD_DATA": str(games_root), **env})
        assert run.returncode == 0, run.stderr[-2000:]
        return json.loads(run.stdout)

    shipped = play(LABEVOLVER_ALFWORLD_TEXTGEN_CACHE="0", LABEVOLVER_ALFWORLD_SAS_CACHE="0")
    cache = str(tmp_path / "sas")
    first = play(LABEVOLVER_ALFWORLD_SAS_CACHE=cache)  # translates and keeps the translation
    assert len(list((tmp_path / "sas").iterdir())) == 3
    again = play(LABEVOLVER_ALFWORLD_SAS_CACHE=cache)  # reads it back
    assert first == shipped and again == shipped
    assert shipped[-1][2] is True  # the walkthrough won: the texts compared include a win
