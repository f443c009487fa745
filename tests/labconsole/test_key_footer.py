"""The footer redraws when the keys it shows change, and only then: Textual asks it to redraw on
every focus change, and mounting its keys again cost more than half of what a Tab between the
panes cost (~0.14 of ~0.2-0.26 s of CPU on a 2-core machine)."""

from __future__ import annotations

from console_snapshot_apps import run_screen_app
from console_testkit import settle, wait_until
from textual.widgets._footer import FooterKey

from labconsole.app.widgets.key_footer import KeyFooter


async def test_a_focus_change_that_keeps_the_keys_keeps_the_footer(scripted_events):
    app = run_screen_app(scripted_events)
    async with app.run_test(size=(160, 45)) as pilot:
        await settle(pilot)
        footer = app.screen.query_one(KeyFooter)
        drawn = list(footer.query(FooterKey))
        assert {k.action.split(".")[-1] for k in drawn} >= {"approve", "veto", "edit"}
        for pane in ("#proposal", "#gate-log", "#lab-state", "#event-log"):
            app.screen.query_one(pane).focus()
            await pilot.pause()
            now = list(footer.query(FooterKey))
            assert len(now) == len(drawn) and all(a is b for a, b in zip(now, drawn)), pane


async def test_the_footer_redraws_when_the_keys_change(scripted_events):
    app = run_screen_app(scripted_events)  # an action waits: approve, veto and edit are offered
    async with app.run_test(size=(160, 45)) as pilot:
        await settle(pilot)
        footer = app.screen.query_one(KeyFooter)

        def actions() -> set[str]:
            return {k.action.split(".")[-1] for k in footer.query(FooterKey)}

        assert {"approve", "veto", "edit"} <= actions()
        # Nothing waits any more: the keys that act on a waiting action leave the footer.
        app.run_screen.query_one("ProposalPane").set_pending(None)
        app.run_screen.refresh_bindings()
        await wait_until(pilot, lambda: "quit" in actions() and not {"approve", "veto", "edit"} & actions(), timeout=10,
                         what="the footer drawn without approve, veto and edit")
