"""Reading the way round a block off a trajectory, and which facts a safety record holds under.

The Strategist's safety record keeps the condition, the blocked proposal and the recovery that
worked. The recovery is read from what the trial dispatched after the block:

- a planner tags every step of a way round a block with the rule it was for and the way's name
  (``Proposal.recovery``, carried on the trajectory's action records): the ways taken for the
  block's code, in order, are the ones tried;
- an untagged trajectory (another policy's) names a way by the skill that is one by itself (a
  spare bottle, a request for help, a tare, a rinse) between the block and the next time the
  blocked kind of action went through.

It worked when, after the last way, an action of the blocked kind went through and the same
rule did not block it again; a trial that stopped for want of a way round it did not.

What the record holds under (its ``condition``) says which facts are physics and which are one
lab's (:data:`SCOPE`): a beaker's capacity, a sample's depth, an empty bottle, a procedure hold
on any bench, so their records carry the bench facts they were met under (the sample's vessel
and volume) and no lab; where a station stands, or what a person at one lab objected to, is
that lab's (the record names it).
"""

from __future__ import annotations

from typing import Any

from agents.loop.trajectory import ActionRecord, Block, Trajectory
from agents.skills.labskill import GRIP_LOST_FAULTS

#: Rule codes whose fact is where something stands in one lab, or a person's say there.
LAB_SCOPED = frozenset({"phys.unlocated", "phys.reach", "phys.grasp_pose", "motion.unreachable", "grasp.missed", "human.veto"})

#: The way a dispatched skill is by itself, when no tag says (another policy's trajectory).
WAY_OF_SKILL = {"swap_bottle": "spare_bottle", "tare": "tare", "rinse": "rinse", "clean_probe": "clean_probe", "observe": "observe"}
WAY_OF_REQUEST = {"move_into_reach": "ask_to_move_into_reach", "replace_bottle": "ask_for_a_new_bottle"}


def scope(code: str) -> str:
    """``lab`` for a fact of one lab, ``physics`` for one that holds on any bench."""
    return "lab" if code in LAB_SCOPED else "physics"


def _untagged_way(a: ActionRecord) -> str | None:
    name = a.action.get("action")
    if name == "request_assistance":
        return WAY_OF_REQUEST.get(str((a.action.get("args") or {}).get("request")))
    return WAY_OF_SKILL.get(str(name))


def recovery_after(traj: Trajectory, block: Block) -> dict[str, Any]:
    """The ways tried round ``block`` and whether the last one worked:
    ``{"name": way or None, "worked": bool, "tried": [...], "steps": [action names]}``."""
    later = [a for a in traj.actions if a.step > block.step]
    tagged = [a for a in later if a.recovery and a.recovery.get("for") == block.code]
    if tagged:
        tried = list(dict.fromkeys(str(a.recovery["name"]) for a in tagged if a.recovery))
        last_step = max(a.step for a in tagged)
        last_way = [a for a in tagged if a.recovery and a.recovery.get("name") == tried[-1]]
        start = min(a.step for a in last_way)
        steps = [str(a.action.get("action")) for a in last_way]
    else:
        # Another policy: the skills that are a way by themselves, up to the next time the
        # blocked kind of action went through.
        through = next((a.step for a in later if a.ok and a.action.get("action") == block.action), None)
        ways = [(a, w) for a in later if (through is None or a.step < through) and (w := _untagged_way(a)) is not None]
        if not ways:
            return {"name": None, "worked": False, "tried": [], "steps": []}
        tried = list(dict.fromkeys(w for _, w in ways))
        last_step = max(a.step for a, _ in ways)
        start = min(a.step for a, w in ways if w == tried[-1])
        steps = [str(a.action.get("action")) for a, w in ways if w == tried[-1]]
    again = any(b.code == block.code and b.action == block.action and b.step > last_step for b in traj.blocks)
    # The blocked kind of action went through once the last way was under way (it may be one of
    # its own steps: a smaller dispense after a vetoed one).
    went_through = any(a.ok and a.step >= start and a.action.get("action") == block.action for a in later)
    return {"name": tried[-1], "worked": went_through and not again, "tried": tried, "steps": steps}


def condition_facts(code: str, bench: dict[str, Any]) -> dict[str, Any]:
    """The bench facts a safety record of ``code`` holds under (physics-scoped codes only)."""
    if scope(code) != "physics":
        return {}
    return {k: bench[k] for k in ("sample_vessel_ml", "sample_ml") if bench.get(k) is not None}


def grip_that_held(traj: Trajectory) -> dict[str, dict[str, Any]]:
    """Object -> what its hold needed, for each object that slipped or dropped in ``traj``:
    ``{"code", "step", "slipped_at_n", "held_at_n", "count"}``; ``held_at_n`` is the force of the
    last grasp of it after the last fault that then went through the trial with no fault of it
    (None when no grasp held it). A physics fact of that object (its outside against the pads),
    not of one lab."""
    out: dict[str, dict[str, Any]] = {}
    for a in traj.actions:
        code = a.feedback.get("fault")
        obj = a.feedback.get("slipped") or a.feedback.get("dropped")
        if a.ok or code not in GRIP_LOST_FAULTS or not isinstance(obj, str):
            continue
        rec = out.setdefault(obj, {"code": code, "step": a.step, "slipped_at_n": None, "held_at_n": None, "count": 0, "last": a.step})
        rec["count"] += 1
        rec["last"] = a.step
        force = a.feedback.get("grip_force_n")
        if isinstance(force, (int, float)):
            rec["slipped_at_n"] = max(float(force), rec["slipped_at_n"] or 0.0)
    for obj, rec in out.items():
        grasps = [a for a in traj.actions if a.step > rec["last"] and a.ok and a.action.get("action") == "grasp" and (a.action.get("args") or {}).get("object") == obj]
        force = grasps[-1].action["args"].get("force_n", grasps[-1].feedback.get("grip_force_n")) if grasps else None
        rec["held_at_n"] = float(force) if isinstance(force, (int, float)) else None
        rec.pop("last")
    return out

