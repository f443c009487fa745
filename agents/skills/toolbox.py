"""The digital tools of LabSkill, answered on the agent's side: no lab time, no lab state.

- ``dose_calculator``: grams of a reagent for a target pH (or a salt for a target EC), from the
  agent's own chemistry model refitted to this trial's measurements (``agents.chemistry_model``),
  never from the lab's hidden profile;
- ``records``: this trial's additions, pours and readings so far;
- ``note``: a line for the trial's record, kept with the trajectory the Strategist reads.

A tool that cannot answer says so as a fault (``tool.*``) the policy can replan from.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from agents.state import LabState
from agents.chemistry_model import DOSE_REAGENTS, fit_to_measurements

MAX_NOTES = 50


class ToolError(Exception):
    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


@dataclass
class ToolBox:
    """The agent's desk: the dose calculator, the run record and its notebook."""

    inventory: dict[str, dict[str, Any]]
    sample_ml: float = 50.0
    notes: list[dict[str, Any]] = field(default_factory=list)

    def label_molar(self) -> dict[str, float]:
        return {i["reagent"]: float(i["label_molar"]) for i in self.inventory.values() if i.get("kind") == "station" and i.get("label_molar")}

    def call(self, name: str, args: dict[str, Any], state: LabState) -> dict[str, Any]:
        """Answer one tool call; raises ``ToolError`` when it cannot."""
        fn = getattr(self, f"_tool_{name}", None)
        if fn is None:
            raise ToolError("tool.unknown", f"no digital tool {name!r}; tools: dose_calculator, records, note")
        return fn(args, state)

    def _tool_dose_calculator(self, args: dict[str, Any], state: LabState) -> dict[str, Any]:
        reagent = args.get("reagent")
        labels = self.label_molar()
        if reagent not in DOSE_REAGENTS or reagent not in labels:
            known = sorted(set(DOSE_REAGENTS) & set(labels))
            raise ToolError("tool.bad_reagent", f"the dose model knows {', '.join(known)}, not {reagent!r}")
        target_ph, target_ec = args.get("target_ph"), args.get("target_ec_us_cm")
        if (target_ph is None) == (target_ec is None):
            raise ToolError("tool.bad_request", "give exactly one of target_ph (acid or base) or target_ec_us_cm (salt)")
        sign = DOSE_REAGENTS[reagent][1]
        if target_ec is not None and sign != 0:
            raise ToolError("tool.bad_request", f"{reagent} moves pH: ask for target_ph")
        if target_ph is not None and sign == 0:
            raise ToolError("tool.bad_request", f"{reagent} is a salt: ask for target_ec_us_cm")
        model, doses, basis = fit_to_measurements(state.additions, state.readings, labels, self.sample_ml)
        if target_ph is not None:
            grams = model.dose_for(reagent, float(target_ph), doses, labels)
        else:
            grams = model.dose_for_ec(reagent, float(target_ec), doses, labels)
        after = dict(doses)
        after[reagent] = after.get(reagent, 0.0) + grams
        ph, ec = model.predict(after, labels)
        out: dict[str, Any] = {
            "reagent": reagent,
            "mass_g": round(grams, 4),
            "predicted_ph": round(ph, 3),
            "predicted_ec_us_cm": round(ec, 1),
            "strength_factor": round(model.k.get(reagent, 1.0), 4),
            "basis": basis,
        }
        if grams == 0.0:
            out["note"] = "already at or past the target in this direction: no addition of this reagent helps"
        return out

    def _tool_records(self, args: dict[str, Any], state: LabState) -> dict[str, Any]:
        return {
            "additions": [{k: v for k, v in a.to_dict().items() if k in ("reagent", "mass_g", "requested_g") and v is not None} for a in state.additions],
            "pours": [{k: p[k] for k in ("source", "target", "requested_g", "delivered_g") if k in p} for p in state.pours],
            "readings": [{"ph": r.ph, "ec_us_cm": r.ec_us_cm, "after_additions": r.after_additions} for r in state.readings],
            "notes": [n["text"] for n in self.notes],
        }

    def _tool_note(self, args: dict[str, Any], state: LabState) -> dict[str, Any]:
        text = str(args.get("text", "")).strip()
        if not text:
            raise ToolError("tool.bad_request", "a note needs some text")
        if len(self.notes) >= MAX_NOTES:
            raise ToolError("tool.notebook_full", f"at most {MAX_NOTES} notes per trial")
        self.notes.append({"text": text, "t_lab": state.t_lab, "additions": len(state.additions)})
        return {"noted": len(self.notes)}
