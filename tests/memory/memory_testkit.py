"""Record factories shared by the experience-bank tests (a unique module name: the tests
folders have no __init__.py, so pytest puts this folder on sys.path)."""

from __future__ import annotations

from typing import Any


from memory import Experience


def ph_skill(
    initial_ph: float = 6.8,
    g_per_ph: float = 4.0,
    reagent: str = "HCl",
    text: str = "add ~4 g HCl per pH unit, then re-measure",
    kind: str = "skill",
    **extra: Any,
) -> Experience:
    """A pH-task experience; only the fields a test varies are parameters."""
    return Experience(
        kind=kind,
        task="ph",
        condition={"task": "ph", "target_ph": 5.0, "initial_ph": initial_ph, "reagent": reagent, "lab_id": "lab-1"},
        payload={"g_per_ph": g_per_ph},
        text=text,
        goal_text="bring the beaker to pH 5.0 ± 0.2",
        **extra,
    )


def ops(changes: list) -> list[tuple[str, str]]:
    """(op, experience_id) pairs of a change list, for compact assertions."""
    return [(c.op, c.experience_id) for c in changes]
