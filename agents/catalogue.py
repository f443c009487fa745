"""The agent's labware catalogue: what each labware item of the default bench looks like.

This is the agent's own calibration of appearance (colour-coded tubes and bottles, a black
probe, a grey rod), written down once by whoever set up the bench, like a labware definition
file in a liquid handler. It says nothing about where things are: the Observer finds that out
from the camera every trial.
"""

from __future__ import annotations

from agents.perception import Appearance

DEFAULT_CATALOGUE: dict[str, Appearance] = {
    "beaker": Appearance("beaker", (137, 156, 164), 0.14, 0.065),
    "probe": Appearance("probe", (15, 15, 18), 0.16, 0.012),
    "rod": Appearance("rod", (112, 112, 105), 0.18, 0.012),
    "rinse_cup": Appearance("rinse_cup", (241, 255, 255), 0.06, 0.05),
    "tube_water": Appearance("tube", (58, 91, 153), 0.10, 0.016),
    "tube_acid": Appearance("tube", (145, 32, 25), 0.10, 0.016),
    "tube_base": Appearance("tube", (98, 33, 130), 0.10, 0.016),
    "tube_salt": Appearance("tube", (153, 131, 17), 0.10, 0.016),
    "station_water": Appearance("station", (64, 96, 150), 0.18, 0.07),
    "station_acid": Appearance("station", (151, 37, 28), 0.18, 0.07),
    "station_base": Appearance("station", (100, 34, 132), 0.18, 0.07),
    "station_salt": Appearance("station", (154, 130, 16), 0.18, 0.07),
}
