"""What a bench offers besides the arm's own skills: spare bottles, and a lab assistant.

``ServiceActions`` is mixed into ``sim.actions.LabActions``:

- ``swap_bottle {target: station}``: the arm takes the spare bottle of the station's reagent
  from the shelf and puts it on the station's dispenser (``LabCfg.spare_bottles``: one of each;
  the spare is of the same lot, so it is as strong as the bottle it replaces). The arm must be
  empty-handed and reach the station.
- ``request_assistance {request, target, reason}``: a person (the lab assistant) does one of a
  bounded set of physical jobs the bench supports (:data:`ASSIST_REQUESTS`), with the arm parked
  while they work: ``move_into_reach`` puts a station (and its tube) or a piece of labware back
  on its place of the standard bench layout; ``replace_bottle`` puts a full bottle from the
  store on a station. Anything else is refused (``assist.unsupported``). Whether anyone answers
  at all is the trial's choice (an ``--assistant`` that never helps never reaches the lab).

Both report what changed the way a bench does: the station's stock on the sheet, where the
assistant put things (the camera sees the rest).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import mujoco

from sim import scene as sc
from sim.motion import SAFE_Z, ActionError

if TYPE_CHECKING:
    from sim.motion import Motion
    from sim.physics import BenchPhysics

#: Lab time a spare-bottle swap takes: unscrew the dispenser, swap, prime it, s.
SWAP_BOTTLE_S = 40.0
#: Lab time a person takes for one request (walk over, do it, step back), s.
ASSIST_S = 120.0
#: The jobs the lab assistant does, and what each needs as its target.
ASSIST_REQUESTS: dict[str, str] = {
    "move_into_reach": "a station or a piece of labware, put back on its place of the standard bench",
    "replace_bottle": "a station, whose bottle is replaced by a full one from the store",
}


class ServiceActions:
    """Spare bottles and the lab assistant; mixed into ``LabActions`` (its ``physics``, ``motion``)."""

    physics: "BenchPhysics"
    motion: "Motion"

    def _station(self, target: str) -> Any:
        st = next((s for s in self.physics.scene.stations if s.name == target), None)
        if st is None:
            names = ", ".join(s.name for s in self.physics.scene.stations)
            raise ActionError("station.unknown", f"{target!r} is no station of this bench; stations: {names}")
        return st

    def do_swap_bottle(self, target: str) -> dict[str, Any]:
        lab = self.physics
        st = self._station(target)
        if lab.holding is not None:
            raise ActionError("gripper.full", f"a bottle swap needs both hands free: the gripper holds {lab.holding}")
        if lab.spares_left.get(st.reagent, 0.0) <= 0.0:
            raise ActionError("swap.no_spare", f"the shelf holds no spare {st.reagent} bottle")
        # The arm goes to the bottle (the reach check is the motion's own).
        self.motion.transit(lab.body_pos(st.name)[:2], SAFE_Z)
        lab.advance(SWAP_BOTTLE_S, physics=False)
        lab.stock_left_ml[st.reagent] = float(lab.spares_left.pop(st.reagent))
        self.motion.park()
        return {"swapped": st.name, "reagent": st.reagent, "stock_ml": round(lab.stock_left_ml[st.reagent], 1)}

    def do_request_assistance(self, request: str, reason: str, target: str | None = None) -> dict[str, Any]:
        if request not in ASSIST_REQUESTS:
            raise ActionError("assist.unsupported", f"the lab assistant does {', '.join(ASSIST_REQUESTS)}; not {request!r}")
        if target is None:
            raise ActionError("assist.no_target", f"{request} needs a target: {ASSIST_REQUESTS[request]}")
        lab = self.physics
        if lab.holding is None:
            self.motion.park()  # out of the person's way
        if request == "replace_bottle":
            st = self._station(target)
            lab.advance(ASSIST_S, physics=False)
            lab.stock_left_ml[st.reagent] = float(lab.full_bottle_ml)
            return {"assisted": request, "target": target, "stock_ml": round(lab.stock_left_ml[st.reagent], 1), "done_by": "lab assistant"}
        moved = self._put_back(target)
        lab.advance(1.0)  # what was moved settles
        lab.advance(ASSIST_S - 1.0, physics=False)
        return {"assisted": request, "target": target, "moved": moved, "done_by": "lab assistant"}

    def _put_back(self, target: str) -> dict[str, list[float]]:
        """Put ``target`` (a station with its tube, or labware) on its standard place; returns
        what moved where (x, y, m)."""
        lab = self.physics
        usual = {st.name: st.pos for st in sc.default_stations() + sc.extra_stations()}
        station = next((s for s in lab.scene.stations if s.name == target), None)
        if station is None:
            tube_of = {s.tube: s for s in lab.scene.stations}
            station = tube_of.get(target)
        if station is None or station.name not in usual:
            raise ActionError("assist.no_place", f"the standard bench has no place for {target!r}; the assistant moves stations and their tubes")
        x, y = usual[station.name]
        lab.move_fixed_body(station.name, (x, y))
        m, d = lab.model, lab.data
        tube_xy = (x, 0.12)  # the rack's row in front of the stations (sim.scene.tubes_for)
        qadr = m.joint(f"{station.tube}_free").qposadr[0]
        d.qpos[qadr : qadr + 2] = tube_xy
        d.qvel[m.joint(f"{station.tube}_free").dofadr[0] : m.joint(f"{station.tube}_free").dofadr[0] + 6] = 0.0
        mujoco.mj_forward(m, d)
        lab.set_home(station.tube, lab.body_pos(station.tube))
        return {station.name: [x, y], station.tube: list(tube_xy)}
