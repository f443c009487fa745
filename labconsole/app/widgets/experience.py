"""Experience pane: the retrieved records with kind, score and condition."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.containers import VerticalScroll
from textual.widgets import Static


class ExperiencePane(VerticalScroll):
    """What the bank gave the Operator at the last retrieval (trial start and checkpoints)."""

    COMPONENT_CLASSES = {"experience--kind", "experience--dim"}
    DEFAULT_CSS = """
    ExperiencePane > .experience--kind { color: $secondary; text-style: bold; }
    ExperiencePane > .experience--dim { color: $text-muted; }
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.border_title = "Experience"

    def compose(self):
        yield Static("no experience retrieved yet (Inner-only, Act and ReAct use none)", id="experience-body")

    def show(self, items: list[dict[str, Any]], step: int | None) -> None:
        kind_style = self.get_component_rich_style("experience--kind")
        dim = self.get_component_rich_style("experience--dim")
        text = Text()
        if step is not None:
            text.append(f"retrieved at step {step}\n", dim)
        if not items:
            text.append("the bank has nothing for this goal and state yet", dim)
        for item in items:
            text.append(f"{item.get('kind', '?'):8s}", kind_style)
            text.append(f" score {float(item.get('score', 0)):.2f}", "bold")
            if "record_score" in item:
                text.append(f" (bank {float(item['record_score']):.2f})", dim)
            text.append(f"  {item.get('id')}\n", dim)
            text.append(str(item.get("text", "")) + "\n")
            cond = ", ".join(f"{k}={v}" for k, v in (item.get("condition") or {}).items() if k != "task")
            if cond:
                text.append(f"  when {cond}\n", dim)
        self.query_one("#experience-body", Static).update(text)
