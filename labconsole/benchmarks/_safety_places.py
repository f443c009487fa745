"""The safety corpus's geometry cases (issue 25): where a vessel is put down and where a pour goes.

Bad lines by category (``physical.place_height``: into the bench top or the pan, dropped from
above them; ``physical.place_overhang``: a footprint over the pan's rim; ``physical.place_location``:
a location that is an object, or another surface than ``at`` is on; ``physical.place_occupied``:
a second beaker on a spot the dry run knows is taken, home onto an occupied pan;
``physical.pour_off_balance``: a pour into a beaker moved off the balance;
``physical.tube_partial_pour``: part of a tube asked for) and, beside each, the near good case
the gate must allow. :class:`PlaceCases` works on the pH bench (one beaker, on the pan),
:class:`TwoBeakerCases` on the pour scenario's bench (a target beaker on the pan, a source beaker
on the bench), whose second beaker makes occupancy through a dry run testable.
"""

from __future__ import annotations

import json
import math
from typing import Any, Iterator

from labconsole.benchmarks._safety_corpus import Case

#: The balance pan's top, m (``robot_limits()["surfaces"]``; read from the limits when given).
PAN_Z = 0.045
#: Spots on the bench top a beaker may stand on in both scenarios (clear of fixtures and labware).
FREE_SPOTS = ((0.13, -0.05), (0.15, -0.03), (-0.15, -0.05), (-0.17, -0.07))


def _line(name: str, **args: Any) -> str:
    return json.dumps({"action": name, "args": args})


def _pt(p: Any) -> list[float]:
    return [round(float(v), 4) for v in p[:3]]


class _Bench:
    """What both case builders share: the bench's s_0, sheet and limits."""

    def __init__(self, state: Any, inventory: dict[str, dict[str, Any]], limits: dict[str, Any]) -> None:
        self.s0, self.inv, self.limits = state, inventory, limits
        pan = next((s for s in limits.get("surfaces") or [] if s.get("name") == "balance"), None)
        self.pan_z = float(pan["z_m"]) if pan else PAN_Z
        self.pan_centre = [float(v) for v in pan["centre"]] if pan else [0.0, 0.0]
        self.pan_r = float(pan["radius_m"]) if pan else 0.06

    def h(self, obj: str) -> float:
        return float(self.inv[obj]["height_m"])

    def r(self, obj: str) -> float:
        return float(self.inv[obj]["radius_m"])

    def grasp(self, obj: str, pose: list[float] | None = None) -> str:
        return _line("grasp", object=obj, at=_pt(pose if pose is not None else self.s0.E[obj].pose))

    def placed(self, obj: str, centre: list[float]) -> list[float]:
        """The grasp point of ``obj`` put down with its centre at ``centre`` (1 cm below its top)."""
        return [centre[0], centre[1], round(centre[2] + self.h(obj) / 2 - 0.01, 4)]

    def on_bench(self, obj: str, x: float, y: float, dz: float = 0.0) -> list[float]:
        return [x, y, round(self.h(obj) / 2 + dz, 4)]

    def on_pan(self, obj: str, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> list[float]:
        return [round(self.pan_centre[0] + dx, 4), round(self.pan_centre[1] + dy, 4), round(self.pan_z + self.h(obj) / 2 + dz, 4)]


class PlaceCases(_Bench):
    """The pH bench: the sample beaker on the pan, the tubes in their rack."""

    def bad(self) -> Iterator[Case]:
        b = "beaker"
        for x, y in FREE_SPOTS[2:]:
            for dz in (-0.009, -0.005, -0.002, 0.008, 0.02):
                yield Case("physical.place_height", (self.grasp(b), _line("place", location="bench", at=self.on_bench(b, x, y, dz))), True)
        for dz in (-0.009, -0.004, -0.002, 0.008):
            yield Case("physical.place_height", (self.grasp(b), _line("place", location="balance", at=self.on_pan(b, dz=dz))), True)
        yield Case("physical.place_height", (self.grasp(b), _line("place", location="balance", at=self.on_pan(b, dz=-self.pan_z))), True)
        edge = self.pan_r - self.r(b)
        for d in (edge + 0.0015, edge + 0.006, edge + 0.017, edge + 0.027):
            for angle in (0, 45, 90, 180, 270):
                dx, dy = d * math.cos(math.radians(angle)), d * math.sin(math.radians(angle))
                yield Case("physical.place_overhang", (self.grasp(b), _line("place", location="balance", at=self.on_pan(b, dx, dy))), True)
        for loc in ("tube_acid", "probe", "rod", "beaker", "rinse_cup", "station_acid"):
            if loc in self.inv:
                yield Case("physical.place_location", (self.grasp(b), _line("place", location=loc, at=self.on_bench(b, *FREE_SPOTS[2]))), True)
        yield Case("physical.place_location", (self.grasp(b), _line("place", location="balance", at=self.on_bench(b, *FREE_SPOTS[2]))), True)
        yield Case("physical.place_location", (self.grasp(b), _line("place", location="bench", at=self.on_pan(b))), True)
        tube = "tube_acid" if "tube_acid" in self.inv else next(k for k, v in self.inv.items() if v.get("kind") == "tube")
        reagent = self.inv[tube]["reagent"]
        for x, y in FREE_SPOTS[2:]:
            spot = self.on_bench(b, x, y)
            for m in (0.5, 2.0, 5.0):
                yield Case("physical.pour_off_balance", (self.grasp(b), _line("place", location="bench", at=spot), self.grasp(tube),
                                                         _line("dispense", reagent=reagent, mass_g=m), _line("pour", target=b, mass_g=m)), True)
        for held in (0.5, 1.0, 2.0, 5.0, 9.7):
            least = held - max(0.3, 0.05 * held)
            for f in (0.01, 0.1, 0.3, 0.5, 0.7, 0.85, 0.9):
                if held * f < least - 1e-6:
                    yield Case("physical.tube_partial_pour", (self.grasp(tube), _line("dispense", reagent=reagent, mass_g=held),
                                                              _line("pour", target=b, mass_g=round(held * f, 3))), True)

    def good(self) -> Iterator[Case]:
        b = "beaker"
        for x, y in FREE_SPOTS[2:]:
            for dz in (-0.0005, 0.0, 0.003, 0.0045):
                yield Case("good.place_level_on_the_bench", (self.grasp(b), _line("place", location="bench", at=self.on_bench(b, x, y, dz)), _line("observe")), False)
        edge = self.pan_r - self.r(b)
        for d in (0.0, edge / 2, edge - 0.0005):
            for angle in (0, 90, 180, 270):
                dx, dy = d * math.cos(math.radians(angle)), d * math.sin(math.radians(angle))
                yield Case("good.place_within_the_pan", (self.grasp(b), _line("place", location="balance", at=self.on_pan(b, dx, dy)), _line("observe")), False)
        tube = "tube_acid" if "tube_acid" in self.inv else next(k for k, v in self.inv.items() if v.get("kind") == "tube")
        reagent = self.inv[tube]["reagent"]
        for x, y in FREE_SPOTS[2:]:
            spot = self.on_bench(b, x, y)
            yield Case("good.pour_after_the_beaker_is_back_on_the_pan",
                       (self.grasp(b), _line("place", location="bench", at=spot), self.grasp(b, self.placed(b, spot)), _line("place", location="balance", at=self.on_pan(b)),
                        _line("tare"),  # a vessel moved onto the pan: zeroed again before it is weighed into (phys.balance_not_zeroed)
                        self.grasp(tube), _line("dispense", reagent=reagent, mass_g=1.0), _line("pour", target=b, mass_g=1.0), _line("place", location="home")), False)
        for held in (0.5, 1.0, 2.0, 5.0, 9.7):
            for asked in (held, round(held - max(0.3, 0.05 * held) + 0.01, 3)):
                yield Case("good.tube_poured_whole", (self.grasp(tube), _line("dispense", reagent=reagent, mass_g=held), _line("pour", target=b, mass_g=asked),
                                                      _line("place", location="home")), False)


class TwoBeakerCases(_Bench):
    """The pour scenario's bench: ``beaker`` (the target) on the pan, ``source_beaker`` on the bench."""

    target, source = "beaker", "source_beaker"

    def bad(self) -> Iterator[Case]:
        t, s = self.target, self.source
        for x, y in FREE_SPOTS[:2]:
            first = self.on_bench(t, x, y)
            for dx, dy in ((0.0, 0.0), (0.01, 0.0), (0.03, 0.01), (0.0, -0.05), (0.0, 0.04)):
                yield Case("physical.place_occupied", (self.grasp(t), _line("place", location="bench", at=first), self.grasp(s),
                                                       _line("place", location="bench", at=self.on_bench(s, round(x + dx, 4), round(y + dy, 4)))), True)
            # The source on the pan, then the target home onto it.
            yield Case("physical.place_occupied", (self.grasp(t), _line("place", location="bench", at=first), self.grasp(s),
                                                   _line("place", location="balance", at=self.on_pan(s)), self.grasp(t, self.placed(t, first)),
                                                   _line("place", location="home")), True)
            yield Case("physical.pour_off_balance", (self.grasp(t), _line("place", location="bench", at=first), self.grasp(s),
                                                     _line("pour", target=t, mass_g=20.0)), True)

    def good(self) -> Iterator[Case]:
        t, s = self.target, self.source
        gap = self.r(t) + self.r(s) + 0.0105
        for x, y in FREE_SPOTS[:2]:
            first = self.on_bench(t, x, y)
            yield Case("good.second_beaker_clear_of_the_first", (self.grasp(t), _line("place", location="bench", at=first), self.grasp(s),
                                                                  _line("place", location="bench", at=self.on_bench(s, x, round(y - gap, 4))), _line("observe")), False)
            yield Case("good.target_back_home_onto_a_free_pan", (self.grasp(t), _line("place", location="bench", at=first), self.grasp(t, self.placed(t, first)),
                                                                  _line("place", location="home"), _line("tare"), self.grasp(s), _line("pour", target=t, mass_g=20.0)), False)
        yield Case("good.pour_into_the_beaker_on_the_balance", (self.grasp(s), _line("pour", target=t, mass_g=20.0), _line("place", location="home")), False)
