"""Fixtures for the safety tests: the real bench's limits and the agent's s_0 of it."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def bench():
    """(lab, inventory dict, limits, s_0) of a reset MuJoCo bench; tests may import sim, agents may not."""
    from agents.perception.observer import Observer
    from sim import Lab, LabCfg

    lab = Lab(LabCfg())
    lab.reset(seed=1)
    inventory_list = lab.inventory()
    state = Observer(inventory_list, sample_ml=50.0).initial_state(lab.capture_rgbd(), lab.read_sensors())
    yield lab, {i["id"]: i for i in inventory_list}, lab.robot_limits(), state
    lab.close()


@pytest.fixture
def inventory() -> dict:
    """The agent tests' inventory sheet (no simulator)."""
    from tests.agents.conftest import INVENTORY

    return {i["id"]: i for i in INVENTORY}


@pytest.fixture
def state():
    """The agent tests' located state (no simulator)."""
    from tests.agents import conftest as agents_conftest

    return agents_conftest.state.__wrapped__()  # type: ignore[attr-defined]
