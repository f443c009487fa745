"""A short continual stream on real games: the bank grows and retrieval changes the search."""

from __future__ import annotations

import pytest

from labconsole.experiments.alfworld import StreamConfig, open_bank, run_stream, task_order
from agents.household.methods import get_household_method


def _stream(train_world, method: str, n: int):
    games = task_order(train_world.game_ids(), n, seed=1)
    m = get_household_method(method)
    bank = open_bank(None, m) if m.learns else None
    try:
        return run_stream(StreamConfig(method=method, tasks=n, seed=1), world=train_world, bank=bank, games=games)
    finally:
        if bank is not None:
            bank.close()


def _check_learning(labevolver, react):
    sizes = [r.memory_size for r in labevolver.rows]
    assert sizes[0] > 0 and sizes[-1] > sizes[0], sizes
    advised = [r for r in labevolver.rows if r.search_order]
    assert advised, "no task was searched in an order its retrieved experience suggested"
    assert all(not r.search_order for r in react.rows)


@pytest.mark.timeout(1500)  # 12 games: ~40 s on an idle 2-core machine, far more on a busy one
def test_a_short_stream_grows_the_bank_and_retrieval_reorders_the_search(train_world):
    _check_learning(_stream(train_world, "labevolver", 6), _stream(train_world, "react", 6))


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_a_twenty_task_stream_learns_where_things_are(train_world):
    lab, react = _stream(train_world, "labevolver", 20), _stream(train_world, "react", 20)
    _check_learning(lab, react)
    assert lab.success_at() > react.success_at()
    assert sum(r.steps for r in lab.rows) < sum(r.steps for r in react.rows)
    memp = _stream(train_world, "memp", 20)
    assert memp.rows[-1].memory_size == 20  # one workflow per trajectory, never merged
