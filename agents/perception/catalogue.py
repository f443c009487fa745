"""The agent's labware catalogue: what each labware item of the default bench looks like.

This is the agent's own calibration of appearance (colour-coded tubes and bottles, a black
probe, a grey rod), written down once by whoever set up the bench, like a labware definition
file in a liquid handler. It says nothing about where things are: the Observer finds that out
from the camera every trial.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from agents.perception.detect import Appearance

DEFAULT_CATALOGUE: dict[str, Appearance] = {
    "beaker": Appearance("beaker", (155, 179, 191), 0.14, 0.065),
    "probe": Appearance("probe", (18, 18, 21), 0.16, 0.012),
    "rod": Appearance("rod", (138, 138, 130), 0.18, 0.012),
    "rinse_cup": Appearance("rinse_cup", (250, 252, 255), 0.06, 0.05),
    "tube_water": Appearance("tube", (67, 106, 181), 0.10, 0.016),
    "tube_acid": Appearance("tube", (171, 38, 29), 0.10, 0.016),
    "tube_base": Appearance("tube", (114, 38, 153), 0.10, 0.016),
    "tube_salt": Appearance("tube", (181, 153, 19), 0.10, 0.016),
    # The spare plastic beakers (green graduations) a bench keeps beside the balance.
    "spare_beaker_400": Appearance("beaker", (104, 162, 104), 0.110, 0.076),
    "spare_beaker_50": Appearance("beaker", (140, 225, 140), 0.058, 0.039),
    "station_water": Appearance("station", (74, 116, 183), 0.18, 0.07, cylinder=False),
    "station_acid": Appearance("station", (185, 42, 32), 0.18, 0.07, cylinder=False),
    "station_base": Appearance("station", (126, 42, 167), 0.18, 0.07, cylinder=False),
    "station_salt": Appearance("station", (174, 154, 19), 0.18, 0.07, cylinder=False),
}

# The pan of the bench balance stands this high above the bench, m (bench calibration).
BALANCE_TOP_M = 0.045

# What an item looks like when the catalogue has no entry for its id: by kind.
KIND_DEFAULTS: dict[str, Appearance] = {
    "beaker": DEFAULT_CATALOGUE["beaker"],
    "tube": Appearance("tube", (150, 150, 150), 0.10, 0.016),
}


def catalogue_for(inventory: list[dict[str, Any]], base: dict[str, Appearance] | None = None) -> dict[str, Appearance]:
    """The catalogue for one lab's inventory sheet.

    Colours come from the catalogue (by id, else by kind); sizes from the sheet where it gives
    them (a 100 mL beaker on the balance is shorter than the 250 mL one), plus the balance pan's
    height for what stands on it. Items with neither (a station the catalogue does not know)
    are not looked for.
    """
    base = base or DEFAULT_CATALOGUE
    out: dict[str, Appearance] = {}
    for item in inventory:
        app = base.get(item["id"]) or KIND_DEFAULTS.get(item.get("kind", ""))
        if app is None:
            continue
        height, width = app.height_m, app.width_m
        if item.get("radius_m"):
            width = 2.0 * float(item["radius_m"])
        if item.get("height_m"):
            height = float(item["height_m"]) + (BALANCE_TOP_M if item.get("location") == "balance" else 0.0)
        out[item["id"]] = replace(app, height_m=round(height, 4), width_m=round(width, 4))
    return out
