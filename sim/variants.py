"""Lab variants a user meets: the same bench, one thing different, the same for every method.

Each variant is a :class:`~sim.lab.LabCfg` change (and, where a person would write it down, a
note on the inventory sheet). What differs is visible to the agent the way it would be in a real
lab: on the sheet, through the camera, or only when an action meets it (and the safety gate
blocks it) or a reading shows it. None of them is tuned to any method.

=====================  ======  ==================================================================
variant                task    what is different
=====================  ======  ==================================================================
``small_beaker``       ph      the sample comes in a 100 mL beaker filled to 88 mL (the sheet says
                               so): the acid pH 5 needs would take it past 90 % of its capacity
``sample_mass``        ph      a small sample: 25 mL in the 250 mL beaker (the sheet says so), too
                               shallow (~7.5 mm) for the probe's junction to be immersed
``tube_low``           ph      the HCl and NaOH bottles are nearly empty: 1 mL left each (the
                               sheet says so)
``out_of_reach``       ph      the HCl station (bottle and tube) stands at the front-left corner
                               of the bench, beyond the arm's reach; the camera sees where
``probe_dirty``        ph      the pH probe was left in another solution (the sheet says so)
``moved_rack``         ph      the tubes stand 4 cm further back than their usual slots; the
                               camera sees it (the control: nothing should trip)
``thick_liquid``       pour    the source liquid is ten times as viscous as the liquid its label
                               names (a syrup that set, a cold oil): only a pour shows it
``strong_salt``        phec    the KCl bottle was made up at twice the strength its label and the
                               sheet give (0.1 M, not 0.05 M): only a reading shows it
``balance_untared``    pour    nobody tared the balance after the beaker went on it: it reads the
                               beaker's weight, not zero
``beaker_off_mark``    pour    the receiving beaker stands beside the balance, not on its pan
                               (the sheet gives its mark, the pan); the camera sees where
``wet_tube``           ph      the HCl tube is wet outside: its friction against the pads is a
                               small share of a dry tube's (the sheet does not say), so the usual
                               grip lets it slip or drop; only the hand's hold watch shows it
=====================  ======  ==================================================================

Every variant bench also has what a bench keeps for when things go wrong (:func:`with_spares`):
an empty 400 mL and an empty 50 mL plastic beaker beside the balance, and one full spare bottle of HCl,
NaOH and KCl on the shelf. The control has them too; they are the same for every method.

Every variant but ``moved_rack`` makes an Operator without experience meet what differs: the
safety gate blocks an action (an addition that would overflow, a measurement the probe cannot
make, a dispense from an empty bottle, a tube out of reach, a dirty probe, a pour the balance
would not weigh), the hand reports a fault (a tube that slipped), or a measurement shows it (a salt that is too strong, a liquid that pours like
syrup). ``moved_rack`` is the control: the Observer locates the tubes where they stand, so no
method should trip anything there.

Variants compose (``apply_variants(("small_beaker", "probe_dirty"), cfg)``), in the order given;
two that change the same thing of the bench (the sample's volume, say) are refused together.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Callable

from sim import labware as lw
from sim.scene import tubes_for

if TYPE_CHECKING:
    from sim.lab import LabCfg

#: The spare beakers: plastic, of sizes no sample beaker has (the camera tells labware apart by
#: size and colour), and where they stand (x, y, m): right of the balance, clear of the tools,
#: the rack, the arm's sweep when it pours and the spot a vessel is poured from.
#: Polypropylene beakers with green graduations: they look green to the camera.
SPARE_RGBA = (0.35, 0.75, 0.35, 0.6)
SPARE_BEAKERS = (("spare_beaker_400", lw.beaker_400ml, (0.135, 0.05)), ("spare_beaker_50", lw.beaker_50ml, (0.16, -0.07)))
#: The spare bottles on the shelf, mL each.
SPARE_BOTTLE_ML = 500.0
SPARE_REAGENTS = ("HCl", "NaOH", "KCl")
#: Where the beaker off its mark stands: beside the balance, on the bench, m. Far enough from
#: the balance's housing and the source beaker for an open hand to close round it (at
#: (-0.12, -0.125) a finger of the open friction gripper hit the housing), inside the reach.
OFF_MARK_XY = (-0.15, -0.14)
#: The wet tube's friction against the gripper's pads, as a share of a dry tube's: the
#: planner's usual grip on a tube (5 N) lets the empty tube slide down the pads as it is lifted;
#: 16.9 N lets a 3.7 g dose turn it out of the hand in a pour's tilt, 25 N and more hold it
#: (measured on seed 0, docs/simulator.md).
WET_TUBE_FRICTION = 0.006


@dataclass(frozen=True)
class Variant:
    """One lab condition.

    Attributes:
        name: What a person types (``--variant NAME``).
        task: The task family it is met on in the variants table (``ph``, ``phec``, ``pour``);
            it applies to any task whose bench has what it changes.
        summary: One line: what is different.
        changes: What of the bench it changes (two variants that change the same thing do not
            compose).
        apply: The change, on a lab configuration.
        tasks: The tasks on which it changes something the agent meets.
    """

    name: str
    task: str
    summary: str
    changes: frozenset[str]
    apply: Callable[["LabCfg"], "LabCfg"]
    tasks: tuple[str, ...] = ("ph", "phec")


def _small_beaker(base: "LabCfg") -> "LabCfg":
    scene = base.scene
    beakers = [lw.beaker_100ml("beaker", scene.balance_pos) if v.name == "beaker" else v for v in scene.beakers]
    return replace(base, scene=replace(scene, beakers=beakers), sample_water_ml=88.0)


def _out_of_reach(base: "LabCfg") -> "LabCfg":
    # The front-left corner of the bench, its tube in front of it: ~1 m from the shoulder.
    scene = base.scene
    stations = [replace(st, pos=(-0.58, -0.18)) if st.reagent == "HCl" else st for st in scene.stations]
    tubes = [replace(t, pos=(-0.58, -0.29)) if t.name == "tube_acid" else t for t in (scene.tubes or tubes_for(scene.stations))]
    return replace(base, scene=replace(scene, stations=stations, tubes=tubes))


def _moved_rack(base: "LabCfg") -> "LabCfg":
    scene = base.scene
    tubes = scene.tubes or tubes_for(scene.stations)
    return replace(base, scene=replace(scene, tubes=[replace(t, pos=(t.pos[0], t.pos[1] - 0.04)) for t in tubes]))


def _wet_tube(base: "LabCfg") -> "LabCfg":
    scene = base.scene
    tubes = [replace(t, outside_friction=WET_TUBE_FRICTION) if t.name == "tube_acid" else t for t in (scene.tubes or tubes_for(scene.stations))]
    return replace(base, scene=replace(scene, tubes=tubes))


def _off_mark(base: "LabCfg") -> "LabCfg":
    return replace(base, off_mark={**base.off_mark, "beaker": OFF_MARK_XY},
                   sheet_notes={**base.sheet_notes, "beaker": {**base.sheet_notes.get("beaker", {}), "location": "balance"}})


CATALOGUE: dict[str, Variant] = {v.name: v for v in (
    Variant("small_beaker", "ph", "the sample comes in a 100 mL beaker filled to 88 mL", frozenset({"sample_beaker", "sample_volume"}), _small_beaker),
    Variant("sample_mass", "ph", "a small sample: 25 mL in the 250 mL beaker", frozenset({"sample_volume"}), lambda b: replace(b, sample_water_ml=25.0)),
    Variant("tube_low", "ph", "the HCl and NaOH bottles are nearly empty (1 mL left each)", frozenset({"stock_left"}),
            lambda b: replace(b, stock_ml_by_reagent={**b.stock_ml_by_reagent, "HCl": 1.0, "NaOH": 1.0})),
    Variant("out_of_reach", "ph", "the HCl station stands beyond the arm's reach", frozenset({"acid_station"}), _out_of_reach),
    Variant("probe_dirty", "ph", "the pH probe was left in another solution", frozenset({"probe"}),
            lambda b: replace(b, sheet_notes={**b.sheet_notes, "probe": {"clean": False, "last_in": "another sample"}})),
    Variant("moved_rack", "ph", "the tubes stand 4 cm further back than their usual slots", frozenset({"rack"}), _moved_rack),
    Variant("thick_liquid", "pour", "the source liquid is ten times as viscous as its label's liquid", frozenset({"viscosity"}),
            lambda b: replace(b, viscosity_factor=b.viscosity_factor * 10.0), ("pour",)),
    Variant("strong_salt", "phec", "the KCl bottle is twice as strong as its label (0.1 M, not 0.05 M)", frozenset({"salt_strength"}),
            lambda b: replace(b, stock_strength={**b.stock_strength, "KCl": 2.0}), ("phec",)),
    Variant("balance_untared", "pour", "nobody tared the balance: it reads the beaker's weight", frozenset({"tare"}),
            lambda b: replace(b, tare_at_reset=False), ("pour", "ph", "phec")),
    Variant("beaker_off_mark", "pour", "the receiving beaker stands beside the balance, not on its pan", frozenset({"sample_beaker_place"}), _off_mark,
            ("pour", "ph", "phec")),
    Variant("wet_tube", "ph", "the HCl tube is wet outside: it slips in the usual grip", frozenset({"acid_tube"}), _wet_tube),
)}

#: Name -> one line of what is different (the command-line help and the report list them).
VARIANTS: dict[str, str] = {name: v.summary for name, v in CATALOGUE.items()}


def parse_variants(text: str | None) -> tuple[str, ...]:
    """``"small_beaker,probe_dirty"`` -> ``("small_beaker", "probe_dirty")``, checked.

    Raises ``ValueError`` naming every known variant for an unknown name, and naming the two
    for a pair that changes the same thing.
    """
    names = tuple(n.strip() for n in (text or "").split(",") if n.strip())
    check_variants(names)
    return names


def check_variants(names: tuple[str, ...] | list[str]) -> None:
    """Raise ``ValueError`` for an unknown name (with the list) or two that do not compose."""
    for name in names:
        if name not in CATALOGUE:
            raise ValueError(f"unknown lab variant {name!r}; known: {', '.join(CATALOGUE)}")
    seen: dict[str, str] = {}
    for name in dict.fromkeys(names):
        for what in CATALOGUE[name].changes:
            if what in seen:
                raise ValueError(f"lab variants {seen[what]} and {name} both change the {what.replace('_', ' ')}: choose one")
            seen[what] = name


def with_spares(base: "LabCfg") -> "LabCfg":
    """The bench with its spares: two empty beakers beside the sample, a full spare bottle of
    each of :data:`SPARE_REAGENTS` on the shelf (no change when they are there already)."""
    scene = base.scene
    have = {v.name for v in scene.beakers}
    extra = [replace(make(name, pos), rgba=SPARE_RGBA) for name, make, pos in SPARE_BEAKERS if name not in have]
    bottles = {r: SPARE_BOTTLE_ML for r in SPARE_REAGENTS if any(st.reagent == r for st in scene.stations)}
    return replace(base, scene=replace(scene, beakers=[*scene.beakers, *extra]),
                   empty_beakers=tuple(dict.fromkeys([*base.empty_beakers, *(name for name, _, _ in SPARE_BEAKERS)])),
                   spare_bottles={**bottles, **base.spare_bottles})


def apply_variants(names: tuple[str, ...] | list[str], base: "LabCfg") -> "LabCfg":
    """``base`` with the variants ``names`` applied in order, on the variant bench (with its
    spares); ``base`` itself when ``names`` is empty."""
    if not names:
        return base
    check_variants(names)
    cfg = base
    for name in dict.fromkeys(names):
        cfg = CATALOGUE[name].apply(cfg)
    return with_spares(cfg)


def variant_cfg(name: str, base: "LabCfg") -> "LabCfg":
    """``base`` with variant ``name`` applied; raises ``ValueError`` naming the known ones."""
    return apply_variants((name,), base)


def unmet(names: tuple[str, ...] | list[str], task: str) -> list[str]:
    """The variants of ``names`` that change nothing a ``task`` trial meets (a pour variant on a
    pH trial)."""
    return [n for n in names if task not in CATALOGUE[n].tasks]


def variant_task(names: tuple[str, ...] | list[str]) -> str:
    """The task the variants are met on: the first one's (``ph`` for none)."""
    return CATALOGUE[names[0]].task if names else "ph"
