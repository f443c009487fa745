"""The ALFWorld episode screen: four panes, and the person's approve / veto / edit reach the game."""

from __future__ import annotations

import pytest

from agents.household.episode import HouseholdEpisode
from agents.household.methods import get_household_method
from agents.household.policy import PlannerPolicy
from labconsole.app.screens.alfworld import AlfworldApp, AlfworldEpisodeScreen


def _runner(world):
    def run(approver, subscriber):
        return HouseholdEpisode(world, PlannerPolicy(), get_household_method("react"), approver=approver,
                                subscribers=[subscriber]).run("g-scripted")
    return run


async def _wait_pending(screen, pilot):
    for _ in range(1500):  # generous: a busy machine starts the worker late
        await pilot.pause(0.02)
        if screen.pending is not None or screen.result is not None:
            return
    raise AssertionError("the episode never asked for a decision")


@pytest.mark.timeout(600)
async def test_a_person_vetoes_edits_and_approves_commands_of_the_scripted_episode(scripted_room):
    app = AlfworldApp(_runner(scripted_room))
    async with app.run_test() as pilot:
        screen = app.screen
        assert isinstance(screen, AlfworldEpisodeScreen)
        await _wait_pending(screen, pilot)
        assert screen.pending["command"] == "go to cabinet 2"
        assert screen.pending["verdict"]["allowed"]
        await pilot.press("v")  # vetoed: the step is spent looking around
        await _wait_pending(screen, pilot)
        await pilot.press("e")
        screen.query_one("#edit").value = "go to countertop 1"
        await pilot.press("enter")  # edited: the person sends the player elsewhere
        for _ in range(20):
            await _wait_pending(screen, pilot)
            if screen.result is not None:
                break
            await pilot.press("a")
        await _wait_pending(screen, pilot)
    decisions = [e["data"] for e in screen.events if e["type"] == "decision"]
    dispatched = [e["data"]["command"] for e in screen.events if e["type"] == "dispatch"]
    assert decisions[0]["decision"] == "veto" and dispatched[0] == "look"
    assert decisions[1]["decision"] == "edit" and dispatched[1] == "go to countertop 1"
    assert screen.result is not None and screen.result.won
