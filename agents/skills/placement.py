"""Where a held vessel can be put down: the balance pan's centre, or a free spot of the bench.

From what the agent knows only: the surfaces and fixtures the robot's limits give (an
installation drawing of the bench), its own state's object poses, and the inventory sheet's
sizes. The gate's ``phys.place_spot`` rule checks the same things before the place is
dispatched; this picks a spot that passes it.
"""

from __future__ import annotations

import math
from typing import Any

#: Gap kept to neighbours and fixtures beyond the gate's own 10 mm, m.
SPOT_MARGIN_M = 0.015
#: Candidate spots of the bench lie on this grid, m, within this reach of the arm's shoulder.
GRID_M = 0.02
#: The front part of the bench, where labware stands (the stations stand behind it), m.
BENCH_Y = (-0.22, 0.06)
BENCH_X = (-0.40, 0.40)
#: Where a vessel to pour from stands best: the bench spot the pour scenario's source stands on
#: (the arm carries it over the balance and tilts it toward -x from there), m.
POUR_SOURCE_SPOT = (-0.17, -0.06)
#: Kinds whose footprint the sheet gives no radius for, m.
FOOTPRINT_M = {"station": 0.04, "rinse_cup": 0.025, "probe": 0.014, "rod": 0.014, "tube": 0.012, "beaker": 0.035}


def _radius(obj_id: str, inventory: dict[str, dict[str, Any]]) -> float:
    item = inventory.get(obj_id, {})
    r = item.get("radius_m")
    return float(r) if r is not None else FOOTPRINT_M.get(str(item.get("kind")), 0.03)


def _reachable(x: float, y: float, z: float, limits: dict[str, Any]) -> bool:
    env = limits.get("reach_envelope")
    if not env:
        return True
    sx, sy, sz = env["shoulder"]
    wrist = (x, y, z + float(env.get("wrist_offset_m", 0.0)))
    return math.dist(wrist, (sx, sy, sz)) <= float(env["r_max"]) - 0.03 and math.hypot(x - sx, y - sy) >= float(env.get("r_min_horizontal", 0.0)) + 0.03


def spot_on(surface: str, held: str, state: Any, inventory: dict[str, dict[str, Any]], limits: dict[str, Any],
            near: tuple[float, float] | None = None, ignore: tuple[str, ...] = ()) -> list[float] | None:
    """Where ``held``'s centre goes to stand on ``surface`` (``balance`` or ``bench``), m; None
    when no free spot is known. A bench spot is the free one closest to ``near`` (default: the
    front centre of the bench); objects in ``ignore`` will have moved away by then."""
    item = inventory.get(held, {})
    h, r = item.get("height_m"), item.get("radius_m")
    surfaces = {str(s.get("name")): s for s in limits.get("surfaces") or []}
    if h is None or r is None or surface not in surfaces:
        return None
    s = surfaces[surface]
    z = round(float(s["z_m"]) + float(h) / 2, 4)
    if "centre" in s:
        x, y = (float(v) for v in s["centre"])
        return [round(x, 4), round(y, 4), z] if _clear(x, y, float(r), (held, *ignore), state, inventory, limits, surface) else None
    want = near or (0.0, -0.12)
    best: tuple[float, list[float]] | None = None
    nx, ny = int(round((BENCH_X[1] - BENCH_X[0]) / GRID_M)), int(round((BENCH_Y[1] - BENCH_Y[0]) / GRID_M))
    for i in range(nx + 1):
        for j in range(ny + 1):
            x, y = BENCH_X[0] + i * GRID_M, BENCH_Y[0] + j * GRID_M
            if not (float(s["x"][0]) <= x <= float(s["x"][1]) and float(s["y"][0]) <= y <= float(s["y"][1])):
                continue
            if not _reachable(x, y, z + float(h) / 2, limits) or not _clear(x, y, float(r), (held, *ignore), state, inventory, limits, surface):
                continue
            d = math.dist((x, y), want)
            if best is None or d < best[0]:
                best = (d, [round(x, 4), round(y, 4), z])
    return None if best is None else best[1]


def _clear(x: float, y: float, r: float, skip: tuple[str, ...], state: Any, inventory: dict[str, dict[str, Any]], limits: dict[str, Any], surface: str) -> bool:
    gap = 0.010 + SPOT_MARGIN_M
    for fx in limits.get("fixtures") or []:
        if fx["name"] == surface:
            continue
        if fx["x"][0] - r - gap < x < fx["x"][1] + r + gap and fx["y"][0] - r - gap < y < fx["y"][1] + r + gap:
            return False
    for oid, obj in state.E.items():
        if oid in skip or obj.pose is None or obj.location == "gripper":
            continue
        if math.hypot(x - obj.pose[0], y - obj.pose[1]) - r - _radius(oid, inventory) < gap:
            return False
    return True
