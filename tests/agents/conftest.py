"""Shared fixtures for the agent tests: an inventory sheet and a located state, no simulator."""

from __future__ import annotations

import pytest

from agents.state import LabObject, LabState

INVENTORY = [
    {"id": "beaker", "kind": "beaker", "capacity_ml": 250.0, "radius_m": 0.0325, "height_m": 0.095, "mass_g": 62.0, "location": "balance"},
    {"id": "station_acid", "kind": "station", "reagent": "HCl", "label_molar": 0.1, "stock_ml": 500.0, "tube": "tube_acid"},
    {"id": "station_base", "kind": "station", "reagent": "NaOH", "label_molar": 0.1, "stock_ml": 500.0, "tube": "tube_base"},
    {"id": "tube_acid", "kind": "tube", "capacity_ml": 15.0, "radius_m": 0.008, "height_m": 0.1, "reagent": "HCl", "location": "rack"},
    {"id": "tube_base", "kind": "tube", "capacity_ml": 15.0, "radius_m": 0.008, "height_m": 0.1, "reagent": "NaOH", "location": "rack"},
    {"id": "probe", "kind": "probe", "location": "holder"},
    {"id": "rod", "kind": "rod", "location": "holder"},
    {"id": "rinse_cup", "kind": "rinse_cup"},
]
LIMITS = {"reach_min": [-0.45, -0.3, 0.0], "reach_max": [0.45, 0.35, 0.45], "balance_capacity_g": 620.0, "probe_min_immersion_m": 0.012}
POSES = {"beaker": [0.0, 0.0, 0.13], "tube_acid": [-0.2, 0.12, 0.09], "tube_base": [-0.08, 0.12, 0.09], "probe": [0.22, 0.02, 0.15], "rod": [0.22, -0.12, 0.17]}


@pytest.fixture
def inventory() -> dict:
    return {i["id"]: i for i in INVENTORY}


@pytest.fixture
def state() -> LabState:
    s = LabState()
    for item in INVENTORY:
        obj = LabObject(id=item["id"], kind=item["kind"], capacity_ml=item.get("capacity_ml"), reagent=item.get("reagent"), label_molar=item.get("label_molar"), location=item.get("location"))
        if item["id"] in POSES:
            obj.pose = [*POSES[item["id"]], 1.0, 0.0, 0.0, 0.0]
            obj.confidence = 0.9
        s.E[item["id"]] = obj
    s.E["beaker"].liquid_mass_g = 50.0
    s.E["tube_acid"].liquid_mass_g = 0.0
    s.O.balance_g = 0.0
    return s


@pytest.fixture(scope="session")
def sim_lab():
    """One simulated bench for the tests that render scenes (tests may import sim; agents may not)."""
    from sim import Lab, LabCfg

    lab = Lab(LabCfg())
    yield lab
    lab.close()
