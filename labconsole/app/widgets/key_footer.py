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
        self._drawn: tuple | None = None  # the keys the last compose drew (see bindings_changed)

    def compose(self) -> ComposeResult:
        if not self._bindings_ready:
            return
        self._drawn = compact, keys, palette = self._plan()
        self._width = self.size.width or self.app.size.width
        self.compact = compact
        for key, display, description, action, enabled, tooltip in keys:
            yield FooterKey(key, display, description, action, disabled=not enabled, tooltip=tooltip).data_bind(compact=Footer.compact)
        if palette is not None:
            key, display, description, action, enabled, tooltip = palette
            yield FooterKey(key, display, description, action, classes="-command-palette", disabled=not enabled, tooltip=tooltip)

    def bindings_changed(self, screen) -> None:
        """Redraw only when the keys to show changed. Textual redraws the footer whenever the
        active bindings may have (every focus change): 16 keys mounted again and styled, ~0.14 s
        of the ~0.2-0.26 s a Tab between panes cost on a 2-core machine, for the same keys."""
        self._bindings_ready = True
        if not screen.app.app_focus or not self.is_attached or screen is not self.screen:
            return
        if self._drawn is None or self._plan() != self._drawn:
            self.call_after_refresh(self.recompose)

    def _plan(self) -> tuple[bool, tuple, tuple | None]:
        """What to draw: (compact, the keys, the command palette's key), each key as (key,
        display, description, action, enabled, tooltip)."""
        active = self.screen.active_bindings
        keys, seen = [], set()
        for _node, binding, enabled, tooltip in active.values():
            if binding.show and binding.action not in seen:
                seen.add(binding.action)
                keys.append((binding, enabled, tooltip))
        palette = active.get(self.app.COMMAND_PALETTE_BINDING) if self.show_command_palette and self.app.ENABLE_COMMAND_PALETTE else None
        width = (self.size.width or self.app.size.width) - (14 if palette else 0)
        shown = self._fitting(keys, width)
        compact = len(shown) < len(keys) or self._needed(keys, compact=False) > width
        drawn = tuple((b.key, self.app.get_key_display(b), b.description, b.action, enabled, tooltip) for b, enabled, tooltip in keys if b.action in shown)
        palette_key = None
        if palette is not None:
            _node, b, enabled, tooltip = palette
            palette_key = (b.key, self.app.get_key_display(b), b.description, b.action, enabled, b.tooltip or b.description)
        return compact, drawn, palette_key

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
