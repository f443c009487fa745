"""Supervisor: compresses the trajectory into progress checkpoints.

A checkpoint says what was done, what was learned and what remains, so the Operator's context
stays short; it is taken every ``every_steps`` dispatched steps and on key events (a
measurement), and it triggers a retrieval refresh for methods with experience.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from agents.goals import Goal
from agents.state import LabState

KEY_EVENTS = frozenset({"measure", "pour"})


@dataclass
class Supervisor:
    goal: Goal
    every_steps: int = 6
    _since: int = 0

    def due(self, last_action: str) -> bool:
        self._since += 1
        if last_action in KEY_EVENTS or self._since >= self.every_steps:
            self._since = 0
            return True
        return False

    def checkpoint(self, state: LabState, step: int, gate_blocks: int) -> dict[str, Any]:
        g = self.goal
        done = [f"{a['mass_g']:.3f} g {a['reagent']}" for a in state.additions]
        last = state.readings[-1] if state.readings else None
        progress = 0.0
        learned = []
        remains = g.text()
        if last is not None and last.get("ph") is not None and g.target_ph is not None:
            first = state.readings[0]["ph"]
            span = abs(first - g.target_ph) or 1.0
            progress = max(0.0, min(1.0, 1.0 - abs(last["ph"] - g.target_ph) / span))
            if len(state.readings) >= 2 and state.additions:
                d_ph = last["ph"] - state.readings[-2]["ph"]
                learned.append(f"last addition moved pH by {d_ph:+.2f}")
            remains = f"pH {last['ph']:.2f} -> {g.target_ph:.2f} (+-{g.ph_tolerance})"
        summary = f"step {step}: {len(done)} additions ({', '.join(done) or 'none'}); " + (f"last pH {last['ph']:.2f}; " if last and last.get("ph") is not None else "") + f"{gate_blocks} gate blocks; remaining: {remains}"
        return {"summary": summary, "done": done, "learned": learned, "remaining": remains, "progress": round(progress, 3)}
