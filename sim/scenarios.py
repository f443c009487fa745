"""What is on the bench in each scenario, and what each vessel holds.

``ph`` / ``phec``: the sample beaker on the balance and the reagent stations; ``pour``: an empty
100 mL beaker on the balance and a 250 mL source beaker of water, 50 % sucrose or olive oil.

The ``ph`` sample is the lab's own (its hidden profile's phosphate background, pH ~5 to 8). The
``phec`` protocol hands out a defined buffered sample (:data:`PHEC_SAMPLE`): 0.4 mM KH2PO4 +
0.4 mM Na2HPO4, pH ~7.1, ~120 uS/cm. From it all four of the paper's targets (pH 6 / 9 x EC
200 / 300 uS/cm) are reachable with the shelf's reagents, each in doses a tube can pour (HCl
~1.8 g or NaOH ~2 g of 0.01 M, then KCl 0.4 to 1.4 g of 0.05 M); nothing on the shelf lowers
EC but water, so a sample that starts above 200 uS/cm (the profile's often does) could not
reach EC 200 at pH 9.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from sim import labware as lw
from sim import scene as sc
from sim.chemistry import Solution
from sim.mixing import MixingState
from sim.profile import SampleBuffer

SCENARIOS = ("ph", "phec", "pour")
POUR_LIQUIDS = ("water", "sucrose_50", "olive_oil")


#: Phosphate of the pH-EC sample, mmol/L of sample water (half KH2PO4, half Na2HPO4).
PHEC_PHOSPHATE_MM = 0.8


def sample_for(scenario: str, lab_sample: SampleBuffer) -> SampleBuffer:
    """The sample a scenario hands out: the lab's own for ``ph``, the defined buffer for
    ``phec`` (the lab's volume and temperature)."""
    if scenario != "phec":
        return lab_sample
    half = PHEC_PHOSPHATE_MM / 2
    return replace(lab_sample, kh2po4_mm=half, na2hpo4_mm=half, nacl_mm=0.0)


@dataclass
class Vessel:
    """A container and what is in it.

    Beakers in the pH scenarios hold a PHREEQC ``Solution``; tubes hold one stock
    (``stock_reagent`` at ``stock_molar``); the pour scenario's vessels hold a ``bulk`` liquid
    (water, sucrose_50, olive_oil) that has flow properties but no chemistry.
    """

    cfg: lw.VesselCfg
    solution: Solution | None = None
    stock_reagent: str | None = None
    stock_molar: float | None = None
    stock_g: float = 0.0
    bulk_liquid: str | None = None
    bulk_g: float = 0.0
    mixing: MixingState = field(default_factory=MixingState)
    lip_wet_t: float | None = None  # lab time at which liquid last ran over its lip, s

    @property
    def liquid_g(self) -> float:
        if self.solution is not None:
            return self.solution.mass_g
        return self.stock_g + self.bulk_g

    def remove_liquid(self, g: float) -> None:
        """Take ``g`` of what this vessel holds out of it."""
        if self.solution is not None:
            # What is left has the same composition, less of it (an emptied vessel keeps a
            # trace: a composition, not a volume anyone can measure).
            self.solution = self.solution.scaled(max(self.solution.mass_g - g, 1e-6) / self.solution.mass_g)
        elif self.bulk_liquid is not None and self.stock_reagent is None:
            self.bulk_g = max(0.0, self.bulk_g - g)
        else:
            self.stock_g = max(0.0, self.stock_g - g)

    def receive_liquid(self, g: float, src: Vessel, template: Solution | None = None) -> None:
        """Add ``g`` of what ``src`` holds to this vessel.

        ``template`` is the source's solution at the start of the pour (its composition, which
        pouring does not change), for sources that hold a chemistry sample.
        """
        if self.solution is not None:
            before = self.solution.copy()
            if template is not None:
                self.solution.add_solution(template.scaled(g / template.mass_g))
            elif src.stock_reagent in (None, "water"):
                self.solution.add("water", g=g)
            else:
                self.solution.add(src.stock_reagent, molar=src.stock_molar, g=g)
            self.mixing.add(before)
        elif template is not None and self.bulk_liquid is None:
            # An empty beaker receiving a sample (a transfer): it now holds that sample.
            self.solution = template.scaled(g / template.mass_g)
        else:
            # A target without chemistry (the pour scenario) just gains the liquid.
            self.bulk_liquid = self.bulk_liquid or src.bulk_liquid or "water"
            self.bulk_g += g


def scene_for(base: sc.SceneCfg, scenario: str) -> sc.SceneCfg:
    """The bench of a scenario: pH/EC use ``base``; ``pour`` puts an empty 100 mL beaker on the
    balance and a 250 mL source beaker beside it."""
    if scenario != "pour":
        return base
    return replace(
        base,
        beakers=[lw.beaker_100ml("beaker", base.balance_pos), lw.beaker_250ml("source_beaker", (-0.17, -0.06))],
    )


def parse_scenario(scenario: str, default_liquid: str) -> tuple[str, str]:
    """``"pour:olive_oil"`` -> ``("pour", "olive_oil")``; raises ``ValueError`` naming the valid ones."""
    name, _, liquid = scenario.partition(":")
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; valid: {', '.join(SCENARIOS)} (pour may name a liquid: 'pour:olive_oil')")
    liquid = liquid or default_liquid
    if name == "pour" and liquid not in POUR_LIQUIDS:
        raise ValueError(f"unknown pour liquid {liquid!r}; valid: {', '.join(POUR_LIQUIDS)}")
    return name, liquid
