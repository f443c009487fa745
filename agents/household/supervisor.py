"""The Supervisor for text episodes: a short progress checkpoint every few steps.

It says what was done (searched, held, transformed, placed), what was learned (where objects
were seen) and what remains, so an LLM prompt carries the checkpoint and only later steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from agents.household.goal import HouseholdGoal
from agents.household.state import TextState, kind_of


@dataclass
class HouseholdSupervisor:
    goal: HouseholdGoal
    every_steps: int = 5
    _since: int = 0

    def due(self, won: bool) -> bool:
        self._since += 1
        if won or self._since >= self.every_steps:
            self._since = 0
            return True
        return False

    def checkpoint(self, s: TextState, step: int, blocks: list[str]) -> dict[str, Any]:
        g = self.goal
        placed = [o for o, loc in s.placed.items() if kind_of(o) == g.obj and kind_of(loc) == g.target]
        done = [f"searched {len(s.looked_into)}/{len(s.receptacles)} receptacles"]
        if s.holding:
            done.append(f"holding {s.holding}")
        done += [f"{v}ed {o}" for o, v in s.transformed.items()] + [f"placed {o} in {s.placed[o]}" for o in placed]
        learned = [f"{o} at {loc}" for o, loc in s.where_seen(g.obj)] + [f"gate blocked {c}" for c in sorted(set(blocks))]
        remaining = max(0, g.count - len(placed))
        todo = "use the lamp" if g.task_type == "look_at_obj_in_light" else f"{remaining} {g.obj} to {g.target}"
        progress = (len(placed) / g.count) if g.task_type != "look_at_obj_in_light" else (0.5 if s.holding else 0.0)
        summary = f"step {step}: " + "; ".join(done) + (f". seen: {', '.join(learned)}" if learned else "") + f". remaining: {todo}"
        return {"step": step, "summary": summary, "done": done, "learned": learned, "remaining": todo, "progress": round(progress, 2)}
