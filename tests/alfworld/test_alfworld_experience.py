"""The household experience is compact and general: one strategy record per object type whose
counts add up across episodes, a prior that orders the search for a type never wanted, one
skill per task type, and forgetting that drops a type no episode confirms any more."""

from __future__ import annotations

from agents.household import experience as xp
from agents.household.outer import strategy_payloads
from agents.household.goal import parse_goal
from agents.household.player import search_order
from agents.household.state import TextState
from memory import ExperienceBank


def _episode(goal: str, receptacles: list[str], seen: dict[str, list[str]], won: bool, trial: str) -> xp.Episode:
    s = TextState(receptacles=receptacles)
    for loc, items in seen.items():
        s.looked_into.add(loc)
        s.contents[loc] = list(items)
        for item in items:
            s.found_at.setdefault(item, loc)
    steps = [xp.StepRecord(1, "take x", "", True), xp.StepRecord(2, f"move x to {receptacles[-1]}", "", True)] if won else []
    return xp.Episode(goal=parse_goal(goal), state=s, steps=steps, won=won, trial_id=trial)


def _learn(bank: ExperienceBank, ep: xp.Episode) -> None:
    bank.maintain(xp.extract(ep, strategy_payloads(bank)), [], ep.won, ep.trial_id)


def _strategy(bank: ExperienceBank) -> dict[str, dict]:
    return strategy_payloads(bank)


def test_finds_of_one_object_type_in_two_rooms_merge_into_one_record_with_their_counts():
    bank = ExperienceBank(forgetting=False, max_records=None)
    _learn(bank, _episode("put some mug in sinkbasin", ["countertop 1", "cabinet 1", "cabinet 2", "sinkbasin 1"],
                          {"cabinet 1": [], "cabinet 2": [], "countertop 1": ["mug 1", "apple 1"]}, True, "t1"))
    _learn(bank, _episode("put some mug in sinkbasin", ["countertop 1", "cabinet 3", "sinkbasin 1"],
                          {"countertop 1": ["apple 2"], "cabinet 3": ["mug 2"]}, True, "t2"))
    strategy = _strategy(bank)
    assert set(strategy) == {"mug", xp.ANY}  # no room, no apple: no task wanted an apple
    assert strategy["mug"]["_found"] == {"cabinet": 1, "countertop": 1}
    assert strategy["mug"]["_looked"] == {"cabinet": 3, "countertop": 2}
    skills = bank.retrieve(xp.TASK, "put some mug in sinkbasin", {"task_type": "pick_and_place"}, k=10, kinds=["skill"], log=False)
    assert len(skills) == 1  # one procedure per task type, confirmed by the second win
    assert bank.stats()["experiences"] == 3


def test_a_type_once_wanted_is_counted_wherever_it_is_seen_later():
    bank = ExperienceBank(forgetting=False, max_records=None)
    _learn(bank, _episode("put some apple in fridge", ["diningtable 1", "fridge 1"], {"diningtable 1": ["apple 1"]}, True, "t1"))
    _learn(bank, _episode("put some mug in sinkbasin", ["countertop 1", "sinkbasin 1"],
                          {"countertop 1": ["apple 2", "mug 1"]}, True, "t2"))
    assert _strategy(bank)["apple"]["_found"] == {"countertop": 1, "diningtable": 1}


def test_the_prior_orders_the_search_for_a_type_never_wanted_and_an_objects_own_record_wins_over_it():
    bank = ExperienceBank(forgetting=False, max_records=None)
    for i in range(3):
        _learn(bank, _episode("put some mug in sinkbasin", ["drawer 1", "countertop 1", "sinkbasin 1"],
                              {"drawer 1": [], "countertop 1": [f"mug {i + 1}"]}, True, f"m{i}"))
    for i in range(3):
        _learn(bank, _episode("put some spoon in sinkbasin", ["countertop 1", "drawer 1", "sinkbasin 1"],
                              {"countertop 1": [], "drawer 1": [f"spoon {i + 1}"]}, True, f"s{i}"))
    room = TextState(receptacles=["drawer 1", "drawer 2", "countertop 1", "sinkbasin 1"])
    hits = [h for t in ("cup", xp.ANY) for h in bank.retrieve(xp.TASK, "find", {"object": t}, k=1, kinds=["strategy"], log=False)
            if h.experience.payload["object"] == t]
    cup = xp.advice_from(parse_goal("put some cup in sinkbasin"), hits)
    assert cup.weights["cup"]  # from the prior alone
    hits = [h for t in ("spoon", xp.ANY) for h in bank.retrieve(xp.TASK, "find", {"object": t}, k=1, kinds=["strategy"], log=False)
            if h.experience.payload["object"] == t]
    spoon = xp.advice_from(parse_goal("put some spoon in sinkbasin"), hits)
    assert search_order(room, "spoon", spoon, last="sinkbasin")[:2] == ["drawer 1", "drawer 2"]
    assert spoon.weights["spoon"]["drawer"] > spoon.weights["spoon"]["countertop"]


def test_forgetting_drops_a_type_nothing_confirms_any_more_and_keeps_the_one_seen_every_episode():
    bank = ExperienceBank(forgetting=True, max_records=None)
    _learn(bank, _episode("put some pen in drawer", ["desk 1", "drawer 1"], {"desk 1": ["pen 1"]}, True, "p"))
    for i in range(25):
        _learn(bank, _episode("put some mug in sinkbasin", ["countertop 1", "sinkbasin 1"],
                              {"countertop 1": [f"mug {i + 1}"]}, True, f"m{i}"))
    strategy = _strategy(bank)
    assert "mug" in strategy and xp.ANY in strategy
    assert "pen" not in strategy  # never seen again: faded and deleted
