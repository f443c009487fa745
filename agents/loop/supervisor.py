"""Supervisor: compresses the trajectory into progress checkpoints.

A checkpoint says what was done, what was learned and what remains, in a few lines, so the
Operator's context stays short: the LLM policy's prompt carries the last checkpoint and only
the steps after it, never the whole history. A checkpoint is taken every ``every_steps``
dispatched steps and on key events (a measurement, a pour, a fault), and each one triggers a
retrieval refresh for methods with experience (``agents.loop.trial``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from agents.goals import Goal
from agents.state import LabState, Reading

KEY_EVENTS = frozenset({"measure", "pour"})


@dataclass
class Supervisor:
    goal: Goal
    every_steps: int = 6
    _since: int = 0

    def due(self, last_action: str, ok: bool = True) -> bool:
        """Whether a checkpoint is due after a dispatched ``last_action`` (faults are key events)."""
        self._since += 1
        if last_action in KEY_EVENTS or not ok or self._since >= self.every_steps:
            self._since = 0
            return True
        return False

    def checkpoint(self, state: LabState, step: int, gate_blocks: int, *, block_codes: list[str] | None = None, faults: list[str] | None = None) -> dict[str, Any]:
        """The progress checkpoint after ``step`` (a JSON-serialisable dict).

        Keys: ``step`` (the last step it covers: a prompt adds only later steps), ``summary``
        (one paragraph), ``done``, ``learned``, ``remaining``, ``progress`` (0..1).
        """
        g = self.goal
        done = [f"{a.mass_g:.3f} g {a.reagent}" + (f" (asked {a.requested_g:.3f})" if a.requested_g is not None and abs(a.requested_g - a.mass_g) > 0.02 else "") for a in state.additions]
        learned: list[str] = []
        readings = [r for r in state.readings if r.ph is not None]
        first, last = (readings[0], readings[-1]) if readings else (None, None)
        stale = last is not None and not last.is_current(len(state.additions))
        if len(readings) >= 2 and readings[-1].after_additions > readings[-2].after_additions:
            n0, n1 = readings[-2].after_additions, readings[-1].after_additions
            grams = sum(a.mass_g for a in state.additions[n0:n1])
            d_ph = readings[-1].ph - readings[-2].ph
            reagents = sorted({a.reagent for a in state.additions[n0:n1]})
            if grams > 0:
                learned.append(f"{grams:.3f} g {'+'.join(reagents)} moved pH by {d_ph:+.2f} ({d_ph / grams:+.2f} per g)")
            if g.task == "phec" and readings[-1].ec_us_cm is not None and readings[-2].ec_us_cm is not None:
                learned.append(f"EC moved by {readings[-1].ec_us_cm - readings[-2].ec_us_cm:+.0f} uS/cm")
        missed = [p for p in state.pours if p["delivered_g"] < 0.02]
        if missed:
            learned.append(f"{len(missed)} pour(s) delivered nothing (by the balance): what was asked stayed in the source")
        for code in sorted(set(block_codes or [])):
            learned.append(f"the gate blocked {code} ({(block_codes or []).count(code)}x)")
        for fault in sorted(set(faults or [])):
            learned.append(f"the lab reported {fault} ({(faults or []).count(fault)}x)")
        remains, progress = self._remaining(state, first, last, stale)
        parts = [f"step {step}: {len(done)} additions ({', '.join(done) or 'none'})"]
        if last is not None:
            parts.append("readings: " + " -> ".join(f"pH {r.ph:.2f}" + (f"/EC {r.ec_us_cm:.0f}" if g.task == "phec" and r.ec_us_cm is not None else "") for r in readings[-4:]) + (" (stale: added since)" if stale else ""))
        if learned:
            parts.append("learned: " + "; ".join(learned))
        parts.append(f"{gate_blocks} gate blocks")
        if state.A.holding:
            parts.append(f"holding {state.A.holding}")
        parts.append(f"remaining: {remains}")
        return {"step": step, "summary": "; ".join(parts), "done": done, "learned": learned, "remaining": remains, "progress": round(progress, 3)}

    def _remaining(self, state: LabState, first: Reading | None, last: Reading | None, stale: bool) -> tuple[str, float]:
        g = self.goal
        if g.task == "pour":
            got = state.O.balance_g or 0.0
            target = g.target_mass_g or 0.0
            return f"{max(target - got, 0.0):.2f} g of {g.liquid} to {target:.2f} g (+-{g.mass_tolerance_g})", max(0.0, min(1.0, got / target)) if target else 0.0
        if last is None:
            return f"measure the sample first; goal: {g.text()}", 0.0
        span = abs(first.ph - g.target_ph) or 1.0
        progress = max(0.0, min(1.0, 1.0 - abs(last.ph - g.target_ph) / span))
        remains = f"pH {last.ph:.2f} -> {g.target_ph:.2f} (+-{g.ph_tolerance})"
        if g.task == "phec" and last.ec_us_cm is not None:
            remains += f"; EC {last.ec_us_cm:.0f} -> {g.target_ec_us_cm:.0f} (+-{g.ec_tolerance_us_cm:.0f}) uS/cm"
            ec_span = abs((first.ec_us_cm or last.ec_us_cm) - g.target_ec_us_cm) or 1.0
            progress = 0.5 * progress + 0.5 * max(0.0, min(1.0, 1.0 - abs(last.ec_us_cm - g.target_ec_us_cm) / ec_span))
        if stale:
            remains = "measure again (added since the last reading); " + remains
        return remains, progress
