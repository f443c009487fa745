"""Gate pane: verdicts and decisions as a log (layer, rule code, remedy), and the approval rules."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.containers import Vertical
from textual.widgets import DataTable

from agents.safety.approval import ApprovalRule
from labconsole.app.model import GateEntry
from labconsole.app.widgets.reflow_log import ReflowLog

#: Style (component class) per decision kind.
_DECISION = {"approve": "gate--pass", "veto": "gate--block", "edit": "gate--edit"}


class GateLog(ReflowLog[GateEntry]):
    """One line per verdict or decision; a block says where, what and what to do instead."""

    COMPONENT_CLASSES = {"gate--pass", "gate--block", "gate--edit", "gate--dim"}
    DEFAULT_CSS = """
    GateLog > .gate--pass { color: $success; }
    GateLog > .gate--block { color: $error; text-style: bold; }
    GateLog > .gate--edit { color: $warning; text-style: bold; }
    GateLog > .gate--dim { color: $text-muted; }
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__(min_width=20, **kw)

    def render_entry(self, e: GateEntry) -> Text:
        dim = self.get_component_rich_style("gate--dim")
        step = (f"{e.step:3d} ", dim)
        v = e.data
        if e.kind == "verdict":
            if v.get("allowed"):
                return Text.assemble(step, ("PASS ", self.get_component_rich_style("gate--pass")), (v.get("message", ""), dim))
            return Text.assemble(step, ("BLOCK ", self.get_component_rich_style("gate--block")), (f"{v.get('layer')}/{v.get('code')}", self.get_component_rich_style("gate--block")), f" {v.get('field') or ''}\n    {v.get('message')}\n", ("    remedy: ", dim), f"{v.get('remedy')}")
        kind = v.get("kind", "?")
        line = Text.assemble(step, (kind.upper(), self.get_component_rich_style(_DECISION.get(kind, "gate--dim"))), (" by ", dim), str(v.get("by")))
        if v.get("reason"):
            line.append(f": {v['reason']}")
        regated = v.get("regated")
        if regated is not None:
            line.append("\n    edit re-gated: ", dim)
            line.append("PASS" if regated.get("allowed") else f"BLOCK {regated.get('layer')}/{regated.get('code')}: {regated.get('message')}", self.get_component_rich_style("gate--pass" if regated.get("allowed") else "gate--block"))
        return line


class RulesTable(DataTable):
    """The approval rules in force (deny > ask > allow; ``over`` lets an allow beat an ask)."""

    def on_mount(self) -> None:
        self.cursor_type = "row"
        self.add_columns("rule", "effect", "when")

    def show_rules(self, rules: list[ApprovalRule]) -> None:
        self.clear()
        for r in rules:
            when = r.action if r.action != "*" else "any"
            if r.arg is not None:
                when += f", {r.arg} <= {r.max_value:g}" if r.max_value is not None else f", numeric {r.arg}"
            if r.over:
                when += f" (over {', '.join(r.over)})"
            self.add_row(r.id, r.effect, when, key=r.id)


class GatePane(Vertical):
    """The Gate column: the verdict log above, the approval rules below."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.border_title = "Gate"

    def compose(self):
        yield GateLog(id="gate-log")
        rules = RulesTable(id="rules")
        rules.border_title = "Approval rules"
        yield rules
