"""Aqueous chemistry of a beaker: pH and conductivity from PHREEQC.

A :class:`Solution` is a bookkeeping record (grams of water, moles of each component, temperature);
every property that needs speciation (pH, EC, volume) comes from one PHREEQC run with
``phreeqc.dat`` plus acetate and phthalate, which that database lacks. The composition is passed as
molalities with ``pH 7 charge``: PHREEQC finds the pH that makes the solution electrically neutral.
Because reagents list their cations and anions but never their protons (see :mod:`sim.reagents`),
this is exactly the chemistry of mixing those acids, bases and salts.

Speed: one run costs ~0.5 ms. Results are cached per composition (in the instance and in a small
module-level LRU shared by copies), so a controller polling ``ph`` every physics step pays nothing
until something is added.

Threading: IPhreeqc instances are not thread safe and loading the database costs ~12 ms, so there
is one instance per thread (``threading.local``), created on first use. A per-Solution instance
would pay the load on every ``copy()``; a process-wide one would need a lock around every run.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

from phreeqc import Phreeqc

from sim.reagents import (
    UnknownReagentError,
    get_reagent,
    reagent_names,
    stock_density_g_ml,
    water_density_g_ml,
)

#: Linear temperature coefficient a conductivity meter uses to compensate to 25 C, 1/C.
#: 1.94 %/C is the vendor figure for the 1413 uS/cm KCl standard.
EC_TEMP_COEFF_PER_C = 0.0194

#: log10 of the CO2 partial pressure of air, atm.
AIR_LOG_PCO2 = -3.4

# Acetate and phthalate are not in phreeqc.dat. pKa values from the reference (acetic 4.756,
# phthalic 2.95 / 5.41). Diffusion coefficients (-dw, m2/s) give PHREEQC the conductance:
# acetate 1.089e-9 m2/s is the Nernst-Einstein value for lambda = 40.9 S cm2/mol. The Na/K acetate
# ion pairs are weak (log K about -0.2, Smith & Martell) but real, so they are included.
_EXTRA_SPECIES = """
SOLUTION_MASTER_SPECIES
Acetate   Acetate-     1.0  59.044  59.044
Phthalate Phthalate-2  2.0  164.115 164.115
SOLUTION_SPECIES
Acetate- = Acetate-
    log_k 0
    -dw 1.089e-9
Acetate- + H+ = HAcetate
    log_k 4.756
    delta_h 0.41 kJ
    -dw 1.2e-9
Na+ + Acetate- = NaAcetate
    log_k -0.18
K+ + Acetate- = KAcetate
    log_k -0.27
Phthalate-2 = Phthalate-2
    log_k 0
    -dw 0.75e-9
Phthalate-2 + H+ = HPhthalate-
    log_k 5.408
    -dw 0.8e-9
Phthalate-2 + 2H+ = H2Phthalate
    log_k 8.358
"""

_PUNCH = """
SELECTED_OUTPUT
    -reset false
USER_PUNCH
    -headings pH SC_T vol_L mu C_mol_kgw
    10 PUNCH -LA("H+"), SC, SOLN_VOL, MU, TOT("C")
END
"""


class ChemistryError(ValueError):
    """Anything wrong with a chemistry request: unknown reagent, bad amount, PHREEQC failure."""


@dataclass(frozen=True)
class Equilibrium:
    """What PHREEQC says about a solution at its temperature.

    Attributes:
        ph: pH at the solution temperature (-log10 activity of H+).
        ec_us_cm: Specific conductance compensated to 25 C as a meter reports it, uS/cm
            (``ec_raw_us_cm / (1 + 0.0194 * (T - 25))``).
        ec_raw_us_cm: Specific conductance at the solution temperature, uS/cm.
        volume_ml: Solution volume, mL (PHREEQC's molar volumes).
        ionic_strength: mol/kgw.
        carbon_mol_kgw: Total dissolved inorganic carbon, mol/kgw (nonzero only with CO2 exchange).
    """

    ph: float
    ec_us_cm: float
    ec_raw_us_cm: float
    volume_ml: float
    ionic_strength: float
    carbon_mol_kgw: float


_local = threading.local()


def _engine() -> Phreeqc:
    eng = getattr(_local, "engine", None)
    if eng is None:
        eng = Phreeqc()
        if eng.LoadBuiltInDatabase("phreeqc.dat") != 0:
            raise ChemistryError(f"PHREEQC could not load phreeqc.dat: {eng.GetErrorString()}")
        _local.engine = eng
    return eng


_CACHE: OrderedDict[tuple, Equilibrium] = OrderedDict()
_CACHE_SIZE = 4096
_CACHE_LOCK = threading.Lock()


def _solve(key: tuple) -> Equilibrium:
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    water_g, temp_c, co2, comps = key
    kgw = water_g / 1000.0
    lines = [f"    {el} {mol / kgw:.12g}" for el, mol in comps if mol > 0]
    text = (
        _EXTRA_SPECIES
        + "SOLUTION 1\n    units mol/kgw\n"
        + f"    temp {temp_c:.6g}\n    pH 7 charge\n    -water {kgw:.12g}\n"
        + "\n".join(lines)
        + "\n"
    )
    if co2:
        text += f"EQUILIBRIUM_PHASES 1\n    CO2(g) {AIR_LOG_PCO2} 10\n"
    text += _PUNCH
    eng = _engine()
    if eng.RunString(text) != 0:
        raise ChemistryError(f"PHREEQC failed for {dict(comps)}: {eng.GetErrorString().strip()}")
    out = eng.GetSelectedOutput()
    row = -1  # with EQUILIBRIUM_PHASES the last row is the equilibrated solution
    ec_raw = float(out["SC_T"][row])
    eq = Equilibrium(
        ph=float(out["pH"][row]),
        ec_us_cm=ec_raw / (1.0 + EC_TEMP_COEFF_PER_C * (temp_c - 25.0)),
        ec_raw_us_cm=ec_raw,
        volume_ml=float(out["vol_L"][row]) * 1000.0,
        ionic_strength=float(out["mu"][row]),
        carbon_mol_kgw=float(out["C_mol_kgw"][row]),
    )
    with _CACHE_LOCK:
        _CACHE[key] = eq
        if len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return eq


def _positive(value: float | None, what: str) -> float:
    if value is None or not math.isfinite(value) or value < 0:
        raise ChemistryError(f"{what} must be a finite number >= 0, got {value!r}")
    return float(value)


class Solution:
    """The liquid in one vessel: water, dissolved components and temperature.

    Args:
        water_ml: Pure water to start with, mL (converted to grams at ``temp_c``).
        temp_c: Temperature, C.
        co2_exchange: Equilibrate with air (log pCO2 -3.4) before every evaluation. Off by default:
            a covered or freshly boiled sample; on, the solution picks up carbonic acid.
        solutes: Optional initial solutes, reagent name -> mol.

    Raises:
        ChemistryError: an amount is negative or a reagent is unknown.
    """

    def __init__(
        self,
        water_ml: float = 50.0,
        temp_c: float = 25.0,
        co2_exchange: bool = False,
        solutes: Mapping[str, float] | None = None,
    ) -> None:
        self._temp_c = _positive(temp_c, "temp_c")
        self._water_g = _positive(water_ml, "water_ml") * water_density_g_ml(self._temp_c)
        self._co2 = bool(co2_exchange)
        self._totals: dict[str, float] = {}
        self._mass_g = self._water_g
        self._eq: Equilibrium | None = None
        for name, mol in (solutes or {}).items():
            reagent = self._reagent(name)
            mol = _positive(mol, f"solute {name}")
            self._dissolve(reagent.components, mol)
            self._mass_g += mol * reagent.molar_mass_g_mol

    @classmethod
    def from_molalities(
        cls,
        molalities: Mapping[str, float],
        water_g: float = 1000.0,
        temp_c: float = 25.0,
        co2_exchange: bool = False,
    ) -> "Solution":
        """A solution of reagents at given molalities (mol per kg water), as standards are defined."""
        s = cls(water_ml=0.0, temp_c=temp_c, co2_exchange=co2_exchange)
        s._water_g = _positive(water_g, "water_g")
        s._mass_g = s._water_g
        for name, m in molalities.items():
            reagent = cls._reagent(name)
            mol = _positive(m, f"molality of {name}") * s._water_g / 1000.0
            s._dissolve(reagent.components, mol)
            s._mass_g += mol * reagent.molar_mass_g_mol
        return s

    # -- composition -------------------------------------------------------------------------

    @staticmethod
    def _reagent(name: str):
        try:
            return get_reagent(name)
        except UnknownReagentError as exc:
            raise ChemistryError(exc.args[0]) from None

    def _dissolve(self, components: Mapping[str, float], mol: float) -> None:
        for el, n in components.items():
            self._totals[el] = self._totals.get(el, 0.0) + n * mol
        self._eq = None

    def add(
        self,
        reagent: str,
        *,
        molar: float | None = None,
        ml: float | None = None,
        g: float | None = None,
    ) -> float:
        """Add a reagent and return the mass added, g.

        Three forms:
          * ``add("HCl", molar=0.1, ml=10.0)``: 10 mL of a 0.1 mol/L stock (brings its water).
          * ``add("HCl", molar=0.1, g=10.0)``: 10 g of that stock, as weighed on a balance.
          * ``add("KCl", g=0.05)``: 0.05 g of the solid. ``add("water", ml=...)`` or ``g=``.

        Raises:
            ChemistryError: unknown reagent, a missing/extra/negative amount.
        """
        r = self._reagent(reagent)
        if (ml is None) == (g is None):
            raise ChemistryError(f"add({r.name!r}): give exactly one of ml= or g=")
        if r.is_water:
            if molar is not None:
                raise ChemistryError("add('water'): water has no molar concentration")
            mass = _positive(ml, "ml") * water_density_g_ml(self._temp_c) if ml is not None \
                else _positive(g, "g")
            self._water_g += mass
            self._mass_g += mass
            self._eq = None
            return mass
        if molar is None:
            if ml is not None:
                raise ChemistryError(
                    f"add({r.name!r}, ml=...): a volume needs the stock's molar= concentration; "
                    "a solid is added with g= only"
                )
            mass = _positive(g, "g")
            self._dissolve(r.components, mass / r.molar_mass_g_mol)
            self._mass_g += mass
            return mass
        molar = _positive(molar, "molar")
        rho = stock_density_g_ml(r, molar, self._temp_c)
        volume_ml = _positive(ml, "ml") if ml is not None else _positive(g, "g") / rho
        mass = volume_ml * rho
        mol = molar * volume_ml / 1000.0
        solute_g = mol * r.molar_mass_g_mol
        if solute_g > mass:
            raise ChemistryError(f"{molar} mol/L {r.name} is more solute than its stock can hold")
        self._dissolve(r.components, mol)
        self._water_g += mass - solute_g
        self._mass_g += mass
        return mass

    def copy(self) -> "Solution":
        """An independent copy (shares the cached equilibrium, which is immutable)."""
        s = Solution.__new__(Solution)
        s._temp_c, s._water_g, s._co2 = self._temp_c, self._water_g, self._co2
        s._totals = dict(self._totals)
        s._mass_g, s._eq = self._mass_g, self._eq
        return s

    def add_solution(self, other: "Solution") -> float:
        """Pour ``other`` (a portion of another solution) into this one; returns its mass, g.

        Water, solutes and mass add; the temperature becomes the mass-weighted mean.
        """
        total = self._mass_g + other._mass_g
        if total > 0:
            self._temp_c = (self._temp_c * self._mass_g + other._temp_c * other._mass_g) / total
        self._water_g += other._water_g
        self._mass_g = total
        for k, v in other._totals.items():
            self._totals[k] = self._totals.get(k, 0.0) + v
        self._eq = None
        return other._mass_g

    def scaled(self, factor: float) -> "Solution":
        """The same composition, ``factor`` times the amount (what is left after pouring some off).

        Molalities, pH and EC are unchanged; water, solutes and mass scale by ``factor``.
        """
        f = _positive(factor, "factor")
        s = self.copy()
        s._water_g *= f
        s._mass_g *= f
        s._totals = {k: v * f for k, v in self._totals.items()}
        s._eq = None
        return s

    def blend(self, other: "Solution", weight: float) -> "Solution":
        """A solution whose molalities are ``(1 - weight) * self + weight * other``.

        Used by :mod:`sim.mixing` for the liquid near a probe in a half-mixed beaker. Water mass
        and temperature interpolate the same way.
        """
        w = min(max(float(weight), 0.0), 1.0)
        s = self.copy()
        s._water_g = (1 - w) * self._water_g + w * other._water_g
        s._mass_g = (1 - w) * self._mass_g + w * other._mass_g
        s._temp_c = (1 - w) * self._temp_c + w * other._temp_c
        kg = s._water_g / 1000.0
        els = set(self._totals) | set(other._totals)
        s._totals = {
            el: kg * ((1 - w) * self.molality(el) + w * other.molality(el)) for el in els
        }
        s._eq = None
        return s

    # -- state -------------------------------------------------------------------------------

    @property
    def totals(self) -> Mapping[str, float]:
        """Moles of each dissolved component (K, Na, Cl, P, Acetate, Phthalate; C with CO2)."""
        t = dict(self._totals)
        if self._co2:
            t["C"] = self.equilibrium.carbon_mol_kgw * self._water_g / 1000.0
        return MappingProxyType(t)

    def molality(self, component: str) -> float:
        """Molality of one component, mol/kgw (0 for one that is absent or without water)."""
        if self._water_g <= 0:
            return 0.0
        return self._totals.get(component, 0.0) * 1000.0 / self._water_g

    @property
    def water_g(self) -> float:
        """Mass of water, g."""
        return self._water_g

    @property
    def mass_g(self) -> float:
        """Total mass of liquid (water plus solutes), g."""
        return self._mass_g

    @property
    def temp_c(self) -> float:
        """Temperature, C. Settable: the pH and raw EC follow it."""
        return self._temp_c

    @temp_c.setter
    def temp_c(self, value: float) -> None:
        self._temp_c = _positive(value, "temp_c")
        self._eq = None

    @property
    def co2_exchange(self) -> bool:
        """Whether the solution is equilibrated with air's CO2."""
        return self._co2

    def _key(self) -> tuple:
        comps = tuple(sorted((k, v) for k, v in self._totals.items() if v > 0))
        return (self._water_g, self._temp_c, self._co2, comps)

    @property
    def fingerprint(self) -> tuple:
        """A hashable value that changes whenever the composition or temperature changes."""
        return self._key()

    @property
    def equilibrium(self) -> Equilibrium:
        """The full PHREEQC result (cached until the composition or temperature changes)."""
        if self._eq is None:
            if self._water_g <= 0:
                raise ChemistryError("the solution has no water; add water before measuring")
            self._eq = _solve(self._key())
        return self._eq

    @property
    def ph(self) -> float:
        """pH at the solution temperature."""
        return self.equilibrium.ph

    @property
    def ec_us_cm(self) -> float:
        """Conductivity compensated to 25 C (what an EC meter displays), uS/cm."""
        return self.equilibrium.ec_us_cm

    @property
    def volume_ml(self) -> float:
        """Solution volume, mL (0 when there is no water)."""
        return self.equilibrium.volume_ml if self._water_g > 0 else 0.0

    def __repr__(self) -> str:
        comps = ", ".join(f"{k}={v:.4g} mol" for k, v in sorted(self._totals.items()))
        return f"Solution(water_g={self._water_g:.4g}, temp_c={self._temp_c:g}, {comps})"


__all__ = ["ChemistryError", "Equilibrium", "Solution", "reagent_names", "EC_TEMP_COEFF_PER_C"]
