"""The dose calculator: the agent's own chemistry model of its sample, on PHREEQC.

The agent cannot know the sample's buffer or the bottle's true strength. It assumes what a
chemist would: a phosphate-buffered aqueous sample of the protocol's volume, reagents at their
label concentration, and fits the model's unknowns to what it measured:

- the buffer (total phosphate and how much of it is HPO4--) from the first pH and EC reading;
- an effective-strength factor ``k`` per reagent (true/label concentration, dispenser bias and
  all) from how far each dose actually moved the pH.

The factor is exactly what experience can carry from trial to trial in the same lab.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

from phreeqc import Phreeqc

from agents.state import Addition, Reading, doses

_local = threading.local()

# Reagent -> components it brings (mol per mol of reagent), and the sign of its pH move.
DOSE_REAGENTS: dict[str, tuple[dict[str, float], int]] = {
    "HCl": ({"Cl": 1.0}, -1),
    "NaOH": ({"Na": 1.0}, +1),
    "KCl": ({"K": 1.0, "Cl": 1.0}, 0),
}


def _engine() -> Phreeqc:
    eng = getattr(_local, "engine", None)
    if eng is None:
        eng = Phreeqc()
        eng.LoadBuiltInDatabase("phreeqc.dat")
        _local.engine = eng
    return eng


def _solve(water_g: float, comps: dict[str, float]) -> tuple[float, float]:
    """pH and specific conductance (uS/cm, 25 C) of water + components (mol)."""
    kgw = water_g / 1000.0
    lines = "\n".join(f"    {el} {mol / kgw:.10g}" for el, mol in comps.items() if mol > 0)
    text = f"SOLUTION 1\n    units mol/kgw\n    temp 25\n    pH 7 charge\n    -water {kgw:.10g}\n{lines}\nSELECTED_OUTPUT\n    -reset false\nUSER_PUNCH\n    -headings pH SC\n    10 PUNCH -LA(\"H+\"), SC\nEND\n"
    eng = _engine()
    if eng.RunString(text) != 0:
        raise ValueError(f"dose model: PHREEQC failed: {eng.GetErrorString().strip()}")
    out = eng.GetSelectedOutput()
    return float(out["pH"][-1]), float(out["SC"][-1])


def _bisect(f, lo: float, hi: float, iters: int = 40) -> float:
    flo = f(lo)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass
class SampleModel:
    """The agent's belief about its sample."""

    water_g: float = 50.0
    phosphate_mol: float = 0.0
    basic_fraction: float = 0.0
    fitted: bool = False
    # Effective-strength factor per reagent: mol delivered per g = k * label_molar / 1000.
    k: dict[str, float] = field(default_factory=lambda: {"HCl": 1.0, "NaOH": 1.0, "KCl": 1.0})

    def components(self, doses: dict[str, float], label_molar: dict[str, float]) -> dict[str, float]:
        p = self.phosphate_mol
        comps = {"P": p, "K": p * (1 - self.basic_fraction), "Na": 2 * p * self.basic_fraction, "Cl": 0.0}
        for reagent, grams in doses.items():
            if reagent == "water":
                continue  # water dilutes (it counts in ``predict``'s water) and brings nothing
            brings, _sign = DOSE_REAGENTS[reagent]
            mol = self.k.get(reagent, 1.0) * label_molar[reagent] / 1000.0 * grams
            for comp, per in brings.items():
                comps[comp] = comps.get(comp, 0.0) + per * mol
        return comps

    def predict(self, doses: dict[str, float], label_molar: dict[str, float]) -> tuple[float, float]:
        """Predicted (pH, EC uS/cm) after ``doses`` (reagent -> g of stock)."""
        water = self.water_g + sum(doses.values())
        return _solve(water, self.components(doses, label_molar))

    def predict_ph(self, doses: dict[str, float], label_molar: dict[str, float]) -> float:
        return self.predict(doses, label_molar)[0]

    def fit_buffer(self, ph0: float, ec0_us_cm: float) -> None:
        """Find the phosphate buffer that gives the first reading (pH and EC)."""

        def ph_for(p_mol: float, b: float) -> float:
            self.phosphate_mol, self.basic_fraction = p_mol, b
            return self.predict_ph({}, {})

        def ec_for(p_mol: float) -> float:
            self.phosphate_mol = p_mol
            b = _bisect(lambda bb: ph_for(p_mol, bb) - ph0, 0.0, 0.999, iters=20)
            self.basic_fraction = b
            return _solve(self.water_g, self.components({}, {}))[1] - ec0_us_cm

        lo, hi = math.log(1e-7), math.log(5e-3)  # mol of phosphate in the sample
        log_p = _bisect(lambda lp: ec_for(math.exp(lp)), lo, hi, iters=18)
        ec_for(math.exp(log_p))
        self.fitted = True

    def fit_strength(self, reagent: str, doses: dict[str, float], observed_ph: float, label_molar: dict[str, float]) -> float:
        """Fit ``k[reagent]`` so that the model reproduces a reading taken after ``doses``."""
        other = dict(self.k)

        def err(k: float) -> float:
            self.k = {**other, reagent: k}
            return self.predict_ph(doses, label_molar) - observed_ph

        lo, hi = 0.2, 5.0
        e_lo, e_hi = err(lo), err(hi)
        if (e_lo > 0) == (e_hi > 0):
            k = lo if abs(e_lo) < abs(e_hi) else hi
        else:
            k = _bisect(err, lo, hi, iters=30)
        self.k = {**other, reagent: k}
        return k

    def dose_for(self, reagent: str, target_ph: float, doses: dict[str, float], label_molar: dict[str, float], max_g: float = 12.0) -> float:
        """Grams of ``reagent`` to add on top of ``doses`` to reach ``target_ph``."""
        sign = DOSE_REAGENTS[reagent][1]

        def err(g: float) -> float:
            d = dict(doses)
            d[reagent] = d.get(reagent, 0.0) + g
            return sign * (self.predict_ph(d, label_molar) - target_ph)

        if err(0.0) >= 0:
            return 0.0
        if err(max_g) < 0:
            return max_g
        return _bisect(err, 0.0, max_g, iters=30)

    def dose_for_ec(self, reagent: str, target_ec_us_cm: float, doses: dict[str, float], label_molar: dict[str, float], max_g: float = 12.0) -> float:
        """Grams of a salt stock to add on top of ``doses`` to reach ``target_ec_us_cm``."""

        def err(g: float) -> float:
            d = dict(doses)
            d[reagent] = d.get(reagent, 0.0) + g
            return self.predict(d, label_molar)[1] - target_ec_us_cm

        if err(0.0) >= 0:
            return 0.0
        if err(max_g) < 0:
            return max_g
        return _bisect(err, 0.0, max_g, iters=30)

    def fit_ec_strength(self, reagent: str, doses: dict[str, float], observed_ec: float, label_molar: dict[str, float]) -> float:
        """Fit ``k[reagent]`` of a salt from an EC reading taken after ``doses``."""
        other = dict(self.k)

        def err(k: float) -> float:
            self.k = {**other, reagent: k}
            return self.predict(doses, label_molar)[1] - observed_ec

        e_lo, e_hi = err(0.2), err(5.0)
        k = _bisect(err, 0.2, 5.0, iters=30) if (e_lo > 0) != (e_hi > 0) else (0.2 if abs(e_lo) < abs(e_hi) else 5.0)
        self.k = {**other, reagent: k}
        return k


def fit_to_measurements(additions: list[Addition], readings: list[Reading], label_molar: dict[str, float], water_g: float = 50.0) -> tuple[SampleModel, dict[str, float], str]:
    """The sample model refitted from scratch to a trial's own record.

    The buffer from the first reading (pH and EC); then, for every later reading taken after
    new additions, the strength factor of the reagent added last (its pH move for an acid or a
    base, its EC move for a salt). Returns the model, the cumulative doses so far (g per
    reagent) and a one-line account of what the fit rests on.
    """
    model = SampleModel(water_g=water_g)
    readings = [r for r in readings if r.ph is not None]
    if not readings:
        model.fit_buffer(7.0, 150.0)
        return model, {}, "no reading yet: a typical sample (pH 7.0, 150 uS/cm) is assumed"
    first = readings[0]
    model.fit_buffer(float(first.ph), float(first.ec_us_cm or 100.0))
    fitted: list[str] = []
    seen = first.after_additions
    for r in readings[1:]:
        n = r.after_additions
        if n <= seen or n > len(additions):
            continue
        seen = n
        last = additions[n - 1].reagent
        if last in ("HCl", "NaOH"):
            model.fit_strength(last, doses(additions[:n]), float(r.ph), label_molar)
            fitted.append(last)
        elif last == "KCl" and r.ec_us_cm is not None:
            model.fit_ec_strength(last, doses(additions[:n]), float(r.ec_us_cm), label_molar)
            fitted.append(last)
    basis = f"buffer from the first reading (pH {float(first.ph):.2f})"
    if fitted:
        basis += "; strength of " + ", ".join(sorted(set(fitted))) + " from later readings"
    else:
        basis += "; reagents at their label strength"
    return model, doses(additions), basis
