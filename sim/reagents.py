"""Reagent metadata: what each bottle in the simulated lab contains.

Every reagent is described by the PHREEQC components it brings (per formula unit) and by what a
chemist needs to weigh or pour it: formula, molar mass and the density of a typical aqueous stock.
Protons are never listed as components: the chemistry solves for pH by charge balance, so HCl is
"Cl with no cation", acetic acid is "acetate with no cation", KH2PO4 is "K + P" and so on. That is
exact for any mixture of these salts, acids and bases.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

WATER = "water"


@dataclass(frozen=True)
class Reagent:
    """One reagent the lab stocks.

    Attributes:
        name: Canonical name used by the API (``"HCl"``, ``"acetic_acid"``).
        display_name: Name a technician would read on a label.
        formula: Chemical formula.
        molar_mass_g_mol: Molar mass, g/mol.
        components: PHREEQC component -> mol per mol of reagent (protons excluded, see module doc).
        density_slope_g_ml_per_molar: How a stock's density rises with its concentration:
            rho(c) = rho_water + slope * c, in g/mL per mol/L. Linear fits to handbook densities
            below 1 mol/L, good to ~0.1 %, which is far below what a pour can resolve.
        aliases: Other accepted spellings (matched case-insensitively).
    """

    name: str
    display_name: str
    formula: str
    molar_mass_g_mol: float
    components: Mapping[str, float] = field(default_factory=dict)
    density_slope_g_ml_per_molar: float = 0.0
    aliases: tuple[str, ...] = ()

    def __deepcopy__(self, memo: dict) -> "Reagent":
        # Immutable (frozen, read-only components): copies of a lab may share it.
        return self

    @property
    def is_water(self) -> bool:
        """True for pure water (no solutes)."""
        return self.name == WATER


def _r(name, display, formula, mm, comps, slope, *aliases) -> Reagent:
    return Reagent(name, display, formula, mm, MappingProxyType(dict(comps)), slope, aliases)


REAGENTS: Mapping[str, Reagent] = MappingProxyType(
    {
        r.name: r
        for r in (
            _r(WATER, "Water (deionised)", "H2O", 18.015, {}, 0.0, "H2O", "DI water"),
            _r("HCl", "Hydrochloric acid", "HCl", 36.461, {"Cl": 1}, 0.0178, "hydrochloric acid"),
            _r("NaOH", "Sodium hydroxide", "NaOH", 39.997, {"Na": 1}, 0.0435, "sodium hydroxide"),
            _r(
                "acetic_acid", "Acetic acid", "CH3COOH", 60.052, {"Acetate": 1}, 0.0088,
                "acetic acid", "AcOH", "CH3COOH",
            ),
            _r(
                "sodium_acetate", "Sodium acetate", "CH3COONa", 82.034, {"Na": 1, "Acetate": 1},
                0.040, "sodium acetate", "NaOAc", "CH3COONa",
            ),
            _r(
                "KH2PO4", "Potassium dihydrogen phosphate", "KH2PO4", 136.086, {"K": 1, "P": 1},
                0.090, "potassium dihydrogen phosphate", "monopotassium phosphate",
            ),
            _r(
                "Na2HPO4", "Disodium hydrogen phosphate", "Na2HPO4", 141.959, {"Na": 2, "P": 1},
                0.120, "disodium hydrogen phosphate", "disodium phosphate",
            ),
            _r("KCl", "Potassium chloride", "KCl", 74.551, {"K": 1, "Cl": 1}, 0.0458,
               "potassium chloride"),
            _r("NaCl", "Sodium chloride", "NaCl", 58.443, {"Na": 1, "Cl": 1}, 0.0405,
               "sodium chloride"),
            _r(
                "KHP", "Potassium hydrogen phthalate", "C8H5KO4", 204.222,
                {"K": 1, "Phthalate": 1}, 0.075, "potassium hydrogen phthalate",
            ),
        )
    }
)

_LOOKUP = {
    key.casefold(): r for r in REAGENTS.values() for key in (r.name, *r.aliases)
}


class UnknownReagentError(KeyError):
    """Raised by :func:`get_reagent` for a name that is not stocked."""


def reagent_names() -> list[str]:
    """Canonical names of every reagent, in a stable order."""
    return list(REAGENTS)


def get_reagent(name: str) -> Reagent:
    """Look a reagent up by canonical name or alias (case-insensitive).

    Raises:
        UnknownReagentError: the name is not stocked; the message lists the valid names.
    """
    try:
        return _LOOKUP[name.strip().casefold()]
    except (KeyError, AttributeError):
        raise UnknownReagentError(
            f"unknown reagent {name!r}; valid reagents: {', '.join(reagent_names())}"
        ) from None


def water_density_g_ml(temp_c: float) -> float:
    """Density of air-free pure water, g/mL (Tanaka et al. 2001, valid 0-40 C).

    0.99820 at 20 C and 0.99705 at 25 C, matching the reference table.
    """
    t = temp_c
    return 0.999974950 * (1 - (t - 3.983035) ** 2 * (t + 301.797) / (522528.9 * (t + 69.34881)))


def stock_density_g_ml(reagent: Reagent, molar: float, temp_c: float = 25.0) -> float:
    """Density of an aqueous stock of ``reagent`` at ``molar`` mol/L, g/mL."""
    return water_density_g_ml(temp_c) + reagent.density_slope_g_ml_per_molar * molar
