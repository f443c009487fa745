"""Goals of the tasks and their success criteria, judged on measurements only."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

TASKS = ("ph", "phec", "pour")
#: Liquids the pour task knows (the simulator's ``sim.scenarios.POUR_LIQUIDS``; a test keeps the
#: two lists equal, since the agent may not import the simulator).
POUR_LIQUIDS = ("water", "sucrose_50", "olive_oil")
#: The liquid a pour goal pours when none is named (the one place this default is written).
DEFAULT_LIQUID = "water"


@dataclass(frozen=True)
class Goal:
    """g. ``ph``: target pH +- tolerance; ``phec`` adds EC; ``pour``: a mass of a liquid.

    ``liquid`` is one of :data:`POUR_LIQUIDS` for a pour (:data:`DEFAULT_LIQUID` when not named)
    and None for the other tasks: it travels to the lab as itself (``LabInterface.reset``).
    """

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
        if self.task == "pour" and self.liquid is None:
            object.__setattr__(self, "liquid", DEFAULT_LIQUID)  # frozen: the one normalisation
        if self.task == "pour" and self.liquid not in POUR_LIQUIDS:
            raise ValueError(f"unknown liquid {self.liquid!r}; known liquids: {', '.join(POUR_LIQUIDS)} (--liquid)")

    def text(self) -> str:
        if self.task == "ph":
            return f"bring the beaker to pH {self.target_ph:.2f} +- {self.ph_tolerance:.2f}"
        if self.task == "phec":
            return f"bring the beaker to pH {self.target_ph:.2f} +- {self.ph_tolerance:.2f} and EC {self.target_ec_us_cm:.0f} +- {self.ec_tolerance_us_cm:.0f} uS/cm"
        return f"pour {self.target_mass_g:.2f} g of {self.liquid} into the beaker"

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


# ---- goal values a person may ask for (CLI and the New-trial dialog call this) -------------
#: pH values at all, and what this bench can reach: its whole beaker headroom (200 g of the
#: 0.01 M HCl or NaOH into the 50 mL sample) takes an unbuffered sample to pH 2.13 or 11.86 in
#: the agent's chemistry model (``SampleModel().predict_ph({"HCl": 200.0}, ...)``); a buffer
#: narrows that further.
PH_SCALE = (0.0, 14.0)
REACHABLE_PH = (2.2, 11.8)
#: EC (uS/cm) this bench can reach: 200 g of its 0.05 M KCl gives ~5400 uS/cm in the model.
REACHABLE_EC_US_CM = (1.0, 5000.0)
#: What one pour can put in the 250 mL beaker next to the 50 mL sample (g).
MAX_POUR_G = 200.0


def goal_problems(goal: Goal) -> list[str]:
    """What is wrong with a goal's values, one sentence each with the valid range (empty: fine).

    Out-of-range values (a pH of 15, a negative tolerance or mass, an unknown liquid) and goals
    this bench cannot reach are both refused before a trial starts.
    """
    problems: list[str] = []
    if goal.task in ("ph", "phec"):
        ph = goal.target_ph
        lo, hi = REACHABLE_PH
        if ph is None or not PH_SCALE[0] <= ph <= PH_SCALE[1]:
            problems.append(f"target pH {ph} is not a pH: give a value between {lo} and {hi} (the pH scale is 0..14; this bench reaches {lo}..{hi})")
        elif not lo <= ph <= hi:
            problems.append(f"target pH {ph} is out of reach: this bench's 0.01 M acid and base reach pH {lo}..{hi} within the beaker's capacity")
        if not 0.01 <= goal.ph_tolerance <= 2.0:
            problems.append(f"pH tolerance {goal.ph_tolerance} is out of range: give 0.01..2.0 (the meter reads to 0.01)")
    if goal.task == "phec":
        ec = goal.target_ec_us_cm
        lo, hi = REACHABLE_EC_US_CM
        if ec is None or not lo <= ec <= hi:
            problems.append(f"target EC {ec} uS/cm is out of range: give {lo:g}..{hi:g} uS/cm")
        if not 0.0 < goal.ec_tolerance_us_cm <= 1000.0:
            problems.append(f"EC tolerance {goal.ec_tolerance_us_cm} uS/cm is out of range: give more than 0 and at most 1000")
    if goal.task == "pour":
        mass = goal.target_mass_g
        if mass is None or not 0.0 < mass <= MAX_POUR_G:
            problems.append(f"target mass {mass} g is out of range: give more than 0 and at most {MAX_POUR_G:g} g (the beaker holds 250 mL beside the sample)")
        if goal.liquid not in POUR_LIQUIDS:
            problems.append(f"unknown liquid {goal.liquid!r}: use one of {', '.join(POUR_LIQUIDS)}")
    return problems
