"""The hidden lab profile: what is really in this lab, which the agent has to learn.

A profile is generated deterministically from ``(lab_id, seed)``: the true concentration of every
stock bottle (labels say 0.1 M, the bottle is within +/-20 %), the sample's background phosphate
buffer, each liquid's flow constants, the balance lag, the mixing times and the pH electrode's
calibration error. It persists as JSON per lab id, so experience gathered in one run stays true in
the next, and it drifts: every ``new_bottle_every`` trials a bottle is replaced by a new one with
a different true concentration (so stale experience must lose to fresh).

Only the simulator reads this. Nothing here may reach the agent.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sim.chemistry import Solution
from sim.balance import BalanceSpec
from sim.mixing import MixingParams
from sim.pouring import Liquid
from sim.reagents import get_reagent

PROFILE_VERSION = 1

#: Stock bottles on the shelf and their label concentrations, mol/L.
#: The titrants are dilute on purpose: a 15 mL tube keeps a ~0.07 g wetting film and will not
#: pour less than ~0.2 g at all, so a dose must be grams, not drops (the paper's platform doses
#: grams of acid too). At 0.01 mol/L, pH 7 -> 5 in a 1 mM phosphate sample is ~5 g.
STOCK_LABELS: dict[str, float] = {
    "HCl": 0.01,
    "NaOH": 0.01,
    "acetic_acid": 0.1,
    "KCl": 0.05,
    "NaCl": 1.0,
    "KH2PO4": 0.1,
    "Na2HPO4": 0.1,
}

#: Largest relative deviation of a bottle from its label.
MAX_STOCK_DEVIATION = 0.20


@dataclass
class StockBottle:
    """One bottle of stock solution.

    Attributes:
        reagent: Canonical reagent name.
        label_molar: What the label says, mol/L.
        true_molar: What is in the bottle, mol/L.
        bottle_no: 1 for the first bottle, +1 for each replacement.
    """

    reagent: str
    label_molar: float
    true_molar: float
    bottle_no: int = 1


@dataclass
class SampleBuffer:
    """The sample the lab hands out each trial: water with a phosphate background.

    Attributes:
        water_ml: Volume of the sample, mL.
        kh2po4_mm: KH2PO4, mmol/L of sample water.
        na2hpo4_mm: Na2HPO4, mmol/L.
        nacl_mm: NaCl background electrolyte, mmol/L.
        temp_c: Sample temperature, C.
    """

    water_ml: float = 50.0
    kh2po4_mm: float = 1.0
    na2hpo4_mm: float = 0.0
    nacl_mm: float = 0.0
    temp_c: float = 25.0

    def make_solution(self, co2_exchange: bool = False) -> Solution:
        """A fresh :class:`~sim.chemistry.Solution` of this sample."""
        litres = self.water_ml / 1000.0
        return Solution(
            water_ml=self.water_ml,
            temp_c=self.temp_c,
            co2_exchange=co2_exchange,
            solutes={
                "KH2PO4": self.kh2po4_mm * 1e-3 * litres,
                "Na2HPO4": self.na2hpo4_mm * 1e-3 * litres,
                "NaCl": self.nacl_mm * 1e-3 * litres,
            },
        )


#: Flow constants of a pourable liquid: the pour model's own record, so the profile's values
#: go straight into a pour.
LiquidFlow = Liquid


def _flow(name: str, density_g_ml: float, viscosity_mpa_s: float, surface_tension_mn_m: float) -> Liquid:
    return Liquid(name=name, density_g_ml=density_g_ml, viscosity_mpa_s=viscosity_mpa_s, surface_tension_mn_m=surface_tension_mn_m)


@dataclass(frozen=True)
class ProfileChange:
    """One drift event, as :meth:`LabProfile.on_trial` reports it.

    Attributes:
        trial: Trial number at which it happened.
        field: Dotted path of what changed (``"stocks.HCl.true_molar"``).
        old: Value before.
        new: Value after.
        reason: Why (``"new bottle"``).
    """

    trial: int
    field: str
    old: float
    new: float
    reason: str


def _rng(*parts: object) -> np.random.Generator:
    """A generator seeded from a stable hash (Python's ``hash`` is salted per process)."""
    digest = hashlib.sha256("\x1f".join(map(str, parts)).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:16], "little"))


def _bottle_molar(rng: np.random.Generator, label: float) -> float:
    # Truncated normal: most bottles are within ~10 %, none beyond the +/-20 % bound.
    dev = float(np.clip(rng.normal(0.0, 0.08), -MAX_STOCK_DEVIATION, MAX_STOCK_DEVIATION))
    return round(label * (1.0 + dev), 6)


@dataclass
class LabProfile:
    """Everything that is true about one lab and unknown to the agent.

    Attributes:
        lab_id: Identifier of the lab.
        seed: Seed it was generated from.
        stocks: Reagent name -> bottle.
        sample: The sample's background buffer.
        liquids: Liquid name -> flow constants.
        balance_lag_tau_s: Weighing filter time constant, s.
        mixing_stirred_tau_s: Homogenisation time constant with stirring, s.
        mixing_unstirred_tau_s: Without stirring, s.
        ph_slope_fraction: pH electrode slope / 59.16 mV/pH.
        ph_offset: pH electrode zero-point error, pH.
        dispenser_bias: Systematic relative volume error of the dispensers, 1.
        new_bottle_every: A bottle is replaced every this many trials (0: never).
        trial: Last trial applied by :meth:`on_trial`.
        history: Every drift event so far.
    """

    lab_id: str
    seed: int
    stocks: dict[str, StockBottle]
    sample: SampleBuffer
    liquids: dict[str, LiquidFlow]
    balance_lag_tau_s: float
    mixing_stirred_tau_s: float
    mixing_unstirred_tau_s: float
    ph_slope_fraction: float
    ph_offset: float
    dispenser_bias: float
    new_bottle_every: int = 10
    trial: int = 0
    history: list[ProfileChange] = field(default_factory=list)

    @classmethod
    def generate(cls, lab_id: str, seed: int, new_bottle_every: int = 10) -> "LabProfile":
        """Draw a lab deterministically from ``(lab_id, seed)``."""
        rng = _rng("lab-profile", PROFILE_VERSION, lab_id, seed)
        stocks = {
            name: StockBottle(name, label, _bottle_molar(rng, label))
            for name, label in STOCK_LABELS.items()
        }
        # 0.5-2 mM total phosphate, 0-90 % of it as HPO4(2-): starting pH from ~5.1 to ~8.
        total_mm = float(rng.uniform(0.5, 2.0))
        basic = float(rng.uniform(0.0, 0.9))
        sample = SampleBuffer(
            water_ml=50.0,
            kh2po4_mm=round(total_mm * (1 - basic), 4),
            na2hpo4_mm=round(total_mm * basic, 4),
            nacl_mm=round(float(rng.uniform(0.0, 1.0)), 4),
            temp_c=round(float(rng.uniform(22.0, 26.0)), 2),
        )
        t = sample.temp_c
        # Reference values at 20-25 C; per-lab variation stands in for temperature and batch.
        liquids = {
            "water": _flow(
                "water", round(0.9982 - 0.00025 * (t - 20), 5),
                round(1.002 * float(np.exp(-0.024 * (t - 20))), 4), 72.0,
            ),
            "sucrose_50": _flow(
                "sucrose_50", round(float(rng.normal(1.23, 0.005)), 4),
                round(15.0 * float(rng.lognormal(0.0, 0.12)), 3),
                round(float(rng.normal(76.0, 1.0)), 2),
            ),
            "olive_oil": _flow(
                "olive_oil", round(float(rng.normal(0.914, 0.003)), 4),
                round(float(rng.uniform(65.0, 90.0)), 2),
                round(float(rng.normal(32.0, 0.8)), 2),
            ),
        }
        return cls(
            lab_id=lab_id,
            seed=seed,
            stocks=stocks,
            sample=sample,
            liquids=liquids,
            balance_lag_tau_s=round(float(rng.uniform(0.2, 0.8)), 3),
            mixing_stirred_tau_s=round(float(rng.uniform(2.0, 6.0)), 2),
            mixing_unstirred_tau_s=round(float(rng.uniform(180.0, 600.0)), 1),
            ph_slope_fraction=round(float(rng.uniform(0.95, 1.02)), 4),
            ph_offset=round(float(rng.normal(0.0, 0.05)), 4),
            dispenser_bias=round(float(rng.normal(0.0, 0.01)), 4),
            new_bottle_every=new_bottle_every,
        )

    def true_molar(self, reagent: str) -> float:
        """True concentration of the stock bottle of ``reagent``, mol/L."""
        name = get_reagent(reagent).name
        try:
            return self.stocks[name].true_molar
        except KeyError:
            raise KeyError(
                f"no stock bottle of {name!r}; stocked: {', '.join(self.stocks)}"
            ) from None

    def mixing_params(self) -> MixingParams:
        """This lab's mixing time constants for :class:`~sim.mixing.MixingState`."""
        return MixingParams(
            stirred_tau_s=self.mixing_stirred_tau_s, unstirred_tau_s=self.mixing_unstirred_tau_s
        )

    def balance_spec(self, **overrides: float) -> BalanceSpec:
        """A :class:`~sim.balance.BalanceSpec` with this lab's balance lag."""
        return BalanceSpec(**{"lag_tau_s": self.balance_lag_tau_s, **overrides})

    def on_trial(self, n: int) -> list[ProfileChange]:
        """Advance the lab to trial ``n`` and return the drift events that happened on the way.

        A new bottle arrives at trials ``N, 2N, ...`` (``N = new_bottle_every``); which reagent
        and its new concentration are seeded by ``(lab_id, seed, trial)``, so replaying the same
        trials gives the same lab. Calling again with the same or a lower ``n`` changes nothing.
        """
        changes: list[ProfileChange] = []
        for t in range(self.trial + 1, n + 1):
            if self.new_bottle_every > 0 and t % self.new_bottle_every == 0:
                rng = _rng("new-bottle", PROFILE_VERSION, self.lab_id, self.seed, t)
                name = str(rng.choice(sorted(self.stocks)))
                bottle = self.stocks[name]
                new = _bottle_molar(rng, bottle.label_molar)
                changes.append(
                    ProfileChange(t, f"stocks.{name}.true_molar", bottle.true_molar, new,
                                  f"new bottle #{bottle.bottle_no + 1}")
                )
                bottle.true_molar = new
                bottle.bottle_no += 1
        self.trial = max(self.trial, n)
        self.history.extend(changes)
        return changes

    # -- persistence -----------------------------------------------------------------------

    def to_json(self) -> str:
        """JSON text of the whole profile (with its drift history)."""
        return json.dumps({"version": PROFILE_VERSION, **asdict(self)}, indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "LabProfile":
        """Inverse of :meth:`to_json`.

        Raises:
            ValueError: the text is from another profile version or is malformed.
        """
        d = json.loads(text)
        if d.pop("version", None) != PROFILE_VERSION:
            raise ValueError(f"lab profile is not version {PROFILE_VERSION}; regenerate it")
        try:
            d["stocks"] = {k: StockBottle(**v) for k, v in d["stocks"].items()}
            d["sample"] = SampleBuffer(**d["sample"])
            d["liquids"] = {k: LiquidFlow(**v) for k, v in d["liquids"].items()}
            d["history"] = [ProfileChange(**c) for c in d["history"]]
            return cls(**d)
        except (KeyError, TypeError) as exc:
            raise ValueError(f"malformed lab profile: {exc}") from None

    @staticmethod
    def path_for(directory: str | Path, lab_id: str) -> Path:
        """Where the profile of ``lab_id`` lives in ``directory``."""
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in lab_id)
        return Path(directory) / f"lab-{safe}.json"

    def save(self, directory: str | Path) -> Path:
        """Write the profile to ``directory`` (atomically) and return its path."""
        path = self.path_for(directory, self.lab_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(self.to_json())
        tmp.replace(path)
        return path

    @classmethod
    def load_or_create(
        cls, directory: str | Path, lab_id: str, seed: int, new_bottle_every: int = 10
    ) -> "LabProfile":
        """The stored profile of ``lab_id``, or a newly generated (and saved) one.

        A stored profile wins over ``seed``: the lab persists across runs, including its drift.
        """
        path = cls.path_for(directory, lab_id)
        if path.exists():
            return cls.from_json(path.read_text())
        profile = cls.generate(lab_id, seed, new_bottle_every)
        profile.save(directory)
        return profile
