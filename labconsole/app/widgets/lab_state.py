"""Lab state pane: s_t = (A, E, O) as a tree, with the values that just changed highlighted."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Tree

#: Object attributes shown under each labware node, in this order.
OBJECT_FIELDS = ("liquid_mass_g", "last_ph", "last_ec_us_cm", "stirred_since_addition", "clean", "location", "reagent", "pose")
#: Observation fields shown under O.
OBSERVATION_FIELDS = ("balance_g", "balance_stable", "ph", "ec_us_cm", "last_fault")


#: Leaves that hold a position (x, y, z in m): shown in mm, short enough for a narrow pane.
_POSITIONS = frozenset({"tool_pose", "pose"})


def _shown(value: Any, key: str = "") -> str:
    if key in _POSITIONS and isinstance(value, list) and all(isinstance(v, (int, float)) for v in value):
        return ", ".join(str(int(round(v * 1000))) for v in value[:3]) + " mm"  # int: no "-0"
    if isinstance(value, float):
        return f"{value:.3f}"
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in value) + "]"
    return str(value)


def flatten(state: dict[str, Any] | None) -> dict[str, Any]:
    """Path -> shown value for every leaf the pane draws (what "changed" is measured on)."""
    out: dict[str, Any] = {}
    if not state:
        return out
    for k, v in (state.get("A") or {}).items():
        out[f"A.{k}"] = [round(x, 3) for x in v[:3]] if k == "tool_pose" and isinstance(v, list) else v
    for obj_id, obj in (state.get("E") or {}).items():
        if obj.get("kind") == "station":
            continue
        for k in OBJECT_FIELDS:
            v = obj.get(k)
            if v is not None:
                out[f"E.{obj_id}.{k}"] = [round(x, 3) for x in v[:3]] if k == "pose" else v
    for k in OBSERVATION_FIELDS:
        out[f"O.{k}"] = (state.get("O") or {}).get(k)
    out["O.additions"] = len(state.get("additions") or [])
    out["O.readings"] = len(state.get("readings") or [])
    return out


class LabStatePane(Tree[str]):
    """The agent's grounded state (not the simulator's truth): embodiment, environment, observations."""

    COMPONENT_CLASSES = {"lab-state--key", "lab-state--changed", "lab-state--object"}
    DEFAULT_CSS = """
    LabStatePane > .lab-state--key { color: $text-muted; }
    LabStatePane > .lab-state--changed { color: $accent; text-style: bold reverse; }
    LabStatePane > .lab-state--object { text-style: bold; }
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__("s_t", **kw)
        self.border_title = "Lab state"
        self.show_root = False
        self.guide_depth = 2
        self._expanded = {"A", "E", "O", "E.beaker"}
        self.changed: set[str] = set()
        self._shape: tuple[Any, ...] | None = None
        self._leaves: dict[str, Any] = {}
        self._objects: dict[str, Any] = {}

    def on_mount(self) -> None:
        self.root.add_leaf(Text("waiting for the first observation...", style="italic"))

    def on_tree_node_expanded(self, event: Tree.NodeExpanded[str]) -> None:
        if event.node.data:
            self._expanded.add(event.node.data)

    def on_tree_node_collapsed(self, event: Tree.NodeCollapsed[str]) -> None:
        self._expanded.discard(event.node.data or "")

    def show_state(self, state: dict[str, Any] | None, previous: dict[str, Any] | None) -> None:
        """Redraw from ``state``; leaves whose value differs from ``previous`` are highlighted.

        When the tree has the same shape as before (the usual case: one dispatch changes a few
        values) only the labels change, in place: no rebuild, no layout pass.
        """
        if state is None:
            return
        now, before = flatten(state), flatten(previous)
        self.changed = {p for p, v in now.items() if p in before and before[p] != v}
        objects = [(obj_id, obj.get("kind"), f"{obj.get('confidence', 0):.2f}") for obj_id, obj in (state.get("E") or {}).items() if obj.get("kind") != "station"]
        shape = (tuple(now), tuple(objects))
        if shape == self._shape:
            for path, node in self._leaves.items():
                label = self._leaf_label(path, now[path])
                if label != node.label:
                    node.set_label(label)
            for obj_id, kind, conf in objects:
                label = self._object_label(obj_id, kind, conf)
                node = self._objects[obj_id]
                if label != node.label:
                    node.set_label(label)
            return
        self._rebuild(state, now, objects)
        self._shape = shape

    def _leaf_label(self, path: str, value: Any) -> Text:
        key = path.rsplit(".", 1)[-1]
        style = self.get_component_rich_style("lab-state--changed") if path in self.changed else ""
        return Text.assemble((f"{key}: ", self.get_component_rich_style("lab-state--key")), (_shown(value, key), style))

    def _object_label(self, obj_id: str, kind: Any, conf: str) -> Text:
        mark = " *" if any(p.startswith(f"E.{obj_id}.") for p in self.changed) else ""
        # The kind only where the id does not say it already (rinse_cup is a rinse_cup).
        kind_text = "" if kind is None or str(kind) in obj_id else f"{kind}, "
        return Text.assemble((obj_id, self.get_component_rich_style("lab-state--object")), f"  {kind_text}conf {conf}", (mark, self.get_component_rich_style("lab-state--changed")))

    def _rebuild(self, state: dict[str, Any], now: dict[str, Any], objects: list[tuple[str, Any, str]]) -> None:
        self._leaves, self._objects = {}, {}

        def leaf(node: Any, path: str) -> None:
            self._leaves[path] = node.add_leaf(self._leaf_label(path, now[path]), data=path)

        cursor = self.cursor_line
        self.clear()
        a = self.root.add("A  embodiment", data="A", expand="A" in self._expanded)
        for k in (state.get("A") or {}):
            leaf(a, f"A.{k}")
        e = self.root.add("E  environment", data="E", expand="E" in self._expanded)
        for obj_id, kind, conf in objects:
            node = e.add(self._object_label(obj_id, kind, conf), data=f"E.{obj_id}", expand=f"E.{obj_id}" in self._expanded)
            self._objects[obj_id] = node
            for k in OBJECT_FIELDS:
                if f"E.{obj_id}.{k}" in now:
                    leaf(node, f"E.{obj_id}.{k}")
        o = self.root.add("O  observations", data="O", expand="O" in self._expanded)
        for k in (*OBSERVATION_FIELDS, "additions", "readings"):
            leaf(o, f"O.{k}")
        if cursor >= 0:  # keep the reader's place in the tree
            self.call_after_refresh(lambda: setattr(self, "cursor_line", min(cursor, self.last_line)))
