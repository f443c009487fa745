"""The four panes of the run screen: Lab state, Proposal, Gate, Experience."""

from __future__ import annotations

import json
from typing import Any

from rich.text import Text
from textual.containers import VerticalScroll
from textual.widgets import RichLog, Static, Tree


class LabStatePane(Tree):
    """s_t = (A, E, O) as a tree; values that changed since the last update are highlighted."""

    BORDER_TITLE = "Lab state"

    def __init__(self, **kw: Any) -> None:
        super().__init__("s_t", **kw)
        self.border_title = "Lab state"
        self._last: dict[str, Any] = {}
        self.show_root = False

    def show_state(self, state: dict[str, Any]) -> None:
        self.clear()
        flat_prev = self._last
        flat: dict[str, Any] = {}

        def label(path: str, key: str, value: Any) -> Text:
            flat[path] = value
            shown = f"{value:.3f}" if isinstance(value, float) else str(value)
            style = "bold yellow" if path in flat_prev and flat_prev[path] != value else ""
            return Text.assemble((f"{key}: ", "dim"), (shown, style))

        a = self.root.add("A  embodiment", expand=True)
        for k, v in state["A"].items():
            a.add_leaf(label(f"A.{k}", k, v if k != "tool_pose" else [round(x, 3) for x in v[:3]]))
        e = self.root.add("E  environment", expand=True)
        for obj_id, obj in state["E"].items():
            if obj["kind"] == "station":
                continue
            node = e.add(Text.assemble((obj_id, "bold"), f"  ({obj['kind']}, conf {obj['confidence']:.2f})"), expand=obj_id in ("beaker",))
            for k in ("liquid_mass_g", "last_ph", "last_ec_us_cm", "stirred_since_addition", "clean", "location", "pose"):
                v = obj.get(k)
                if v is None:
                    continue
                node.add_leaf(label(f"E.{obj_id}.{k}", k, [round(x, 3) for x in v[:3]] if k == "pose" else v))
        o = self.root.add("O  observations", expand=True)
        for k in ("balance_g", "balance_stable", "ph", "ec_us_cm", "last_fault"):
            o.add_leaf(label(f"O.{k}", k, state["O"].get(k)))
        o.add_leaf(label("additions", "additions", len(state.get("additions", []))))
        self._last = flat


class ProposalPane(VerticalScroll):
    """Intent u_t, action a_t with its arguments, and (on demand) the policy's raw output."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.border_title = "Proposal"
        self.show_raw = False
        self._proposal: dict[str, Any] | None = None
        self._pending = False

    def compose(self):
        yield Static("waiting for the Operator...", id="proposal-body")

    def show(self, proposal: dict[str, Any] | None = None, pending: bool | None = None) -> None:
        if proposal is not None:
            self._proposal = proposal
        if pending is not None:
            self._pending = pending
        p = self._proposal
        if p is None:
            return
        text = Text()
        text.append("intent  ", "dim")
        text.append(p["intent"] + "\n", "bold")
        text.append("action  ", "dim")
        text.append(p["action"].get("action", "?") + "\n", "bold cyan")
        for k, v in p["action"].get("args", {}).items():
            text.append(f"  {k} = ", "dim")
            text.append(json.dumps(v) + "\n")
        if p.get("used_experience"):
            text.append(f"uses experience {', '.join(p['used_experience'])}\n", "green")
        if self._pending:
            text.append("\nAWAITING APPROVAL  [a] approve  [v] veto  [e] edit\n", "bold reverse yellow")
        if self.show_raw:
            text.append("\nraw policy output\n", "dim")
            text.append(p.get("raw", ""))
        self.query_one("#proposal-body", Static).update(text)


class GatePane(RichLog):
    """Gate verdicts and decisions as a log: layer, rule code, remedy."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(wrap=True, markup=False, **kw)
        self.border_title = "Gate"

    def verdict(self, step: int, v: dict[str, Any]) -> None:
        if v["allowed"]:
            self.write(Text.assemble((f"{step:3d} ", "dim"), ("PASS", "green")))
        else:
            self.write(Text.assemble((f"{step:3d} ", "dim"), ("BLOCK ", "bold red"), (f"{v['layer']}/{v['code']}", "red"), f" {v['field'] or ''}\n    {v['message']}\n    remedy: {v['remedy']}"))

    def decision(self, step: int, d: dict[str, Any]) -> None:
        style = {"approve": "green", "veto": "bold red", "edit": "yellow"}[d["kind"]]
        self.write(Text.assemble((f"{step:3d} ", "dim"), (d["kind"].upper(), style), f" by {d['by']}" + (f": {d['reason']}" if d.get("reason") else "")))


class ExperiencePane(VerticalScroll):
    """Retrieved experience: kind, score, condition and text."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.border_title = "Experience"

    def compose(self):
        yield Static("no experience retrieved (Inner-only, Act and ReAct use none)", id="experience-body")

    def show(self, retrieval: dict[str, Any]) -> None:
        text = Text()
        items = retrieval.get("experience", [])
        if not items:
            text.append("the bank has nothing for this goal and state yet", "dim")
        for item in items:
            text.append(f"{item['kind']:8s}", "bold magenta")
            text.append(f" {item['score']:.2f}  {item['id']}\n", "dim")
            text.append(item["text"] + "\n")
            cond = ", ".join(f"{k}={v}" for k, v in item.get("condition", {}).items() if k not in ("task",))
            text.append(f"  when {cond}\n", "dim")
        self.query_one("#experience-body", Static).update(text)
