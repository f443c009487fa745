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
