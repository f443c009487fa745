"""Goals of the tasks and their success criteria, judged on measurements only."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

TASKS = ("ph", "phec", "pour")
#: Liquids the pour task knows (the simulator's ``sim.scenarios.POUR_LIQUIDS``; a test keeps the
#: two lists equal, since the agent may not import the simulator).
POUR_LIQUIDS = ("water", "sucrose_50", "olive_oil")


@dataclass(frozen=True)
class Goal:
    """g. ``ph``: target pH +- tolerance; ``phec`` adds EC; ``pour``: a mass of a liquid."""

    task: str
    target_ph: float | None = None
    ph_tolerance: float = 0.2
    target_ec_us_cm: float | None = None
    ec_tolerance_us_cm: float = 30.0
    liquid: str | None = None
    target_mass_g: float | None = None
    mass_tolerance_g: float = 0.2
    sample_ml: float = 50.0

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; use one of {', '.join(TASKS)}")
        if self.task in ("ph", "phec") and self.target_ph is None:
            raise ValueError(f"task {self.task!r} needs a target pH (--target)")
        if self.task == "phec" and self.target_ec_us_cm is None:
            raise ValueError("task 'phec' needs a target EC (--target-ec, uS/cm)")
        if self.task == "pour" and self.target_mass_g is None:
            raise ValueError("task 'pour' needs a target mass (--mass, g)")
        if self.task == "pour" and (self.liquid or "water") not in POUR_LIQUIDS:
            raise ValueError(f"unknown liquid {self.liquid!r}; known liquids: {', '.join(POUR_LIQUIDS)} (--liquid)")

    @property
    def scenario(self) -> str:
        """The lab scenario this goal is run in (``"pour:olive_oil"`` names the liquid)."""
        return f"pour:{self.liquid or 'water'}" if self.task == "pour" else self.task

    def text(self) -> str:
        if self.task == "ph":
            return f"bring the beaker to pH {self.target_ph:.2f} +- {self.ph_tolerance:.2f}"
        if self.task == "phec":
            return f"bring the beaker to pH {self.target_ph:.2f} +- {self.ph_tolerance:.2f} and EC {self.target_ec_us_cm:.0f} +- {self.ec_tolerance_us_cm:.0f} uS/cm"
        return f"pour {self.target_mass_g:.2f} g of {self.liquid or 'water'} into the beaker"

    def reached(self, final: dict[str, Any]) -> bool:
        """Success from the final *measured* values."""
        if self.task in ("ph", "phec"):
            ph = final.get("ph")
            if ph is None or abs(ph - self.target_ph) > self.ph_tolerance + 1e-9:
                return False
            if self.task == "phec":
                ec = final.get("ec_us_cm")
                return ec is not None and abs(ec - self.target_ec_us_cm) <= self.ec_tolerance_us_cm + 1e-9
            return True
        mass = final.get("mass_g")
        return mass is not None and abs(mass - self.target_mass_g) <= self.mass_tolerance_g + 1e-9

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not None}
