"""The footer: every key when they fit; otherwise the keys a person needs most at the keyboard
(COMPACT_ACTIONS first), drawn compact, so none is cut in the middle. F1 lists all of them."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.events import Resize
from textual.widgets import Footer
from textual.widgets._footer import FooterKey

#: Below this many columns the console uses its compact layout (see app.tcss).
COMPACT_WIDTH = 140
#: Below this many columns, its narrow layout: one pane beside the Proposal.
NARROW_WIDTH = 100
#: Below this many rows, its short layout: every row at its minimum height.
SHORT_HEIGHT = 36
#: The actions a compact footer keeps, in order of need.
COMPACT_ACTIONS = ("approve", "veto", "edit", "preview", "answer_help", "help", "quit", "toggle_pause", "new_trial", "report", "like", "stop", "memory",
                   "close", "run_query", "play", "next_step", "prev_step", "next_pane")


class KeyFooter(Footer):
    """A :class:`textual.widgets.Footer` that drops the less needed keys when narrow."""

    def __init__(self, *args, **kw) -> None:
        super().__init__(*args, **kw)
        self._width: int | None = None

    def compose(self) -> ComposeResult:
        if not self._bindings_ready:
            return
        active = self.screen.active_bindings
        keys, seen = [], set()
        for _node, binding, enabled, tooltip in active.values():
            if binding.show and binding.action not in seen:
                seen.add(binding.action)
                keys.append((binding, enabled, tooltip))
        palette = active.get(self.app.COMMAND_PALETTE_BINDING) if self.show_command_palette and self.app.ENABLE_COMMAND_PALETTE else None
        width = (self.size.width or self.app.size.width) - (14 if palette else 0)
        shown = self._fitting(keys, width)
        self._width = self.size.width or self.app.size.width
        self.compact = len(shown) < len(keys) or self._needed(keys, compact=False) > width
        for binding, enabled, tooltip in keys:
            if binding.action in shown:
                yield FooterKey(binding.key, self.app.get_key_display(binding), binding.description, binding.action,
                                disabled=not enabled, tooltip=tooltip).data_bind(compact=Footer.compact)
        if palette is not None:
            _node, binding, enabled, tooltip = palette
            yield FooterKey(binding.key, self.app.get_key_display(binding), binding.description, binding.action,
                            classes="-command-palette", disabled=not enabled, tooltip=binding.tooltip or binding.description)

    def _needed(self, keys: list, compact: bool) -> int:
        return sum(len(self.app.get_key_display(b)) + len(b.description) + (2 if compact else 3) for b, _, _ in keys)

    def _fitting(self, keys: list, width: int) -> set[str]:
        """The actions to show: all when they fit at full size; else by need while they fit compact."""
        if self._needed(keys, compact=False) <= width:
            return {b.action for b, _, _ in keys}
        rank = {name: i for i, name in enumerate(COMPACT_ACTIONS)}
        order = sorted(keys, key=lambda k: rank.get(k[0].action.split(".")[-1], len(rank)))
        shown, used = set(), 0
        for binding, enabled, tooltip in order:
            need = self._needed([(binding, enabled, tooltip)], compact=True)
            if used + need > width:
                break
            shown.add(binding.action)
            used += need
        return shown

    def on_resize(self, event: Resize) -> None:
        if self._width is not None and event.size.width != self._width:
            self.call_later(self.recompose)
