"""Every screen and dialog usable at 80x24 and 100x30 as well as at the default size.

Pilot tests on the scripted trial (deterministic, no lab): what a person needs must be drawn
whole on the terminal (``fully_on_screen``: inside the screen and not clipped by a container
that scrolled it away), errors where the person looks, nothing cut in the middle of a word.
"""

from __future__ import annotations

import pytest
from console_snapshot_apps import pending_of, replay_app, run_screen_app
from console_testkit import fully_on_screen, screen_text, settle, wait_until
from textual.widgets import Input, Select

from agents.safety.approval import action_hash
from labconsole.app.messages import PreviewReady
from labconsole.app.screens.new_trial import NewTrialScreen
from labconsole.runtime.protocol import Prediction

#: Small terminals a researcher really has (a laptop split, an ssh window) and the snapshot size.
SIZES = [(80, 24), (100, 30), (160, 45)]
sizes = pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])


def _dialog(app):
    return app.screen.query_one(".dialog")


def _inside_screen(app, widget) -> bool:
    return app.screen.region.contains_region(widget.region)


class TestNewTrialDialog:
    """Defect 1: the dialog hid its own error, the speed field and Start/Cancel."""

    @sizes
    async def test_a_bad_target_is_shown_beside_start_and_cancel_and_the_field_is_focused(self, size, scripted_events):
        app = run_screen_app(scripted_events, pending=False)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            await pilot.press("n")
            await pilot.pause()
            dialog = app.screen
            assert isinstance(dialog, NewTrialScreen)
            dialog.query_one("#nt-target", Input).value = "15"
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert app.screen is dialog, "a bad goal must not start a trial"
            error = dialog.query_one("#nt-error")
            assert "15" in str(error.render()) and fully_on_screen(app, error), screen_text(app)
            assert "15" in screen_text(app)
            for button in ("#nt-start", "#nt-cancel"):
                assert fully_on_screen(app, dialog.query_one(button)), screen_text(app)
            target = dialog.query_one("#nt-target", Input)
            assert app.focused is target and fully_on_screen(app, target), screen_text(app)
            assert _inside_screen(app, _dialog(app))

    @sizes
    async def test_every_field_comes_into_view_when_focused(self, size, scripted_events):
        app = run_screen_app(scripted_events, pending=False)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            await pilot.press("n")
            await pilot.pause()
            fields = [w for w in app.screen.query("Input, Select") if w.display and w.parent.display]
            assert any(w.id == "nt-speed" for w in fields)
            for w in fields:
                w.focus()
                await pilot.pause()
                assert fully_on_screen(app, w), f"{w.id} not in view:\n{screen_text(app)}"
                assert fully_on_screen(app, app.screen.query_one("#nt-start"))


    async def test_the_plan_pane_shows_the_bench_the_steps_and_follows_the_form(self, scripted_events):
        app = run_screen_app(scripted_events, pending=False)
        async with app.run_test(size=(160, 45)) as pilot:
            await settle(pilot)
            await pilot.press("n")
            dialog = app.screen
            await wait_until(pilot, lambda: dialog.plan_lines, what="the plan", timeout=90)
            text = "\n".join(dialog.plan_lines)
            assert "bench (inventory sheet)" in text and "steps of the first pass" in text and "dispense HCl" in text, text
            dialog.query_one("#nt-task", Select).value = "pour"
            await wait_until(pilot, lambda: "source_beaker" in "\n".join(dialog.plan_lines), what="the pour's plan", timeout=90)
            assert not dialog.query_one("#nt-target").display and dialog.query_one("#nt-mass").display


class TestPreview:
    """Defect 4: the preview landed below the fold of a short Proposal pane."""

    @sizes
    async def test_the_preview_is_in_view_when_it_arrives(self, size, scripted_events):
        app = run_screen_app(scripted_events)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            action, _ = pending_of(scripted_events)
            prediction = Prediction(action, True, None, "ok", 9.0, {"balance_g": 0.02, "ph": 7.32, "ec_us_cm": 227.0, "holding": "tube_acid"},
                                    {"balance_g": 0.49, "ph": 7.32, "ec_us_cm": 227.0, "holding": "tube_acid"}, {"dispensed_g": 0.47})
            app.screen.post_message(PreviewReady(action_hash(action), prediction))
            await pilot.pause()
            preview = app.screen.query_one("#proposal-preview")
            shown = " ".join(str(preview.render()).split())
            assert "predicted on a copy of the lab: ok after 9.0 s" in shown and "dispensed_g: 0.470" in shown, shown
            assert fully_on_screen(app, preview), screen_text(app)


class TestSmallTerminals:
    """Defect 5: at 80x24 no plots, event log or camera; values cut; dialogs wider than the screen."""

    @sizes
    async def test_plots_events_and_proposal_are_on_screen(self, size, scripted_events):
        app = run_screen_app(scripted_events)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            for wid in ("#proposal", "#plot-ph", "#plot-ec-us-cm", "#plot-balance-g", "#event-log", "#status"):
                widget = app.screen.query_one(wid)
                assert fully_on_screen(app, widget), f"{wid} not whole on screen:\n{screen_text(app)}"
            for wid in ("#plot-ph", "#plot-ec-us-cm", "#plot-balance-g"):
                plot = app.screen.query_one(wid)
                assert plot.size.width >= 20 and plot.size.height >= 5, (wid, plot.size)
            assert app.screen.query_one("#event-log").size.height >= 3  # lines of text
            assert "AWAITING APPROVAL" in screen_text(app)

    @sizes
    async def test_every_pane_can_be_shown_and_its_lines_fit(self, size, scripted_events):
        """Lab state, Gate and Experience: shown side by side when there is room, else one at a
        time (``w`` cycles); no tree line wider than its pane, no gate line cut inside a word."""
        app = run_screen_app(scripted_events)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            seen = set()
            for _ in range(4):
                for wid in ("#lab-state", "#gate", "#experience"):
                    if fully_on_screen(app, app.screen.query_one(wid)):
                        seen.add(wid)
                await pilot.press("w")
                await pilot.pause()
            assert seen == {"#lab-state", "#gate", "#experience"}, seen
            while not fully_on_screen(app, app.screen.query_one("#lab-state")):
                await pilot.press("w")
                await pilot.pause()
            tree = app.screen.query_one("#lab-state")
            width = tree.scrollable_content_region.width
            too_wide = [str(line.node.label) for line in tree._tree_lines
                        if line._get_guide_width(tree.guide_depth, tree.show_root) + tree.process_label(line.node.label).cell_len > width]
            assert not too_wide, (width, too_wide)
            while not fully_on_screen(app, app.screen.query_one("#gate")):
                await pilot.press("w")
                await pilot.pause()
            log = app.screen.query_one("#gate-log")
            lines = [line.text.rstrip() for line in log.lines]
            assert all(len(line) <= log.scrollable_content_region.width for line in lines), lines
            joined = " ".join(" ".join(lines).split())
            assert "remedy: grasp the right object first" in joined, lines

    @sizes
    async def test_approve_like_this_fits_with_its_buttons(self, size, scripted_events):
        app = run_screen_app(scripted_events)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            await pilot.press("l")
            await pilot.pause()
            assert _inside_screen(app, _dialog(app)), (_dialog(app).region, app.screen.region)
            for wid in ("#rule-save", "#rule-cancel", "#rule-error"):
                assert fully_on_screen(app, app.screen.query_one(wid)), screen_text(app)
            for w in app.screen.query("Input, Select"):
                w.focus()
                await pilot.pause()
                assert fully_on_screen(app, w), f"{w.id}:\n{screen_text(app)}"

    @sizes
    @pytest.mark.parametrize("key", ["v", "e", "u", "n", "f3", "f1"])
    async def test_every_dialog_fits_the_terminal(self, size, key, scripted_events):
        app = run_screen_app(scripted_events)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            await pilot.press(key)
            await pilot.pause()
            dialog = _dialog(app)
            assert _inside_screen(app, dialog), (key, dialog.region, screen_text(app))
            for button in app.screen.query("Button"):
                assert fully_on_screen(app, button), (key, button.id, screen_text(app))

    @sizes
    async def test_help_shows_every_column_whole(self, size, scripted_events):
        app = run_screen_app(scripted_events, pending=False)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            await pilot.press("f1")
            await pilot.pause()
            table = app.screen.query_one("#help-keys")
            used = sum(col.get_render_width(table) for col in table.columns.values())
            assert used <= table.scrollable_content_region.width, (used, table.scrollable_content_region.width)
            assert "question_mark" not in screen_text(app) and "f1, ?" in screen_text(app)


class TestNotices:
    """Defect 11: toasts covered the status bar and the dialogs for ~5 s."""

    @sizes
    async def test_an_acknowledgement_covers_neither_the_status_bar_nor_a_dialog(self, size, scripted_events):
        app = run_screen_app(scripted_events)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            await pilot.press("m")
            await pilot.pause()
            assert "approval mode: never" in screen_text(app)
            status = app.screen.query_one("#status")
            toasts = list(app.screen.query("Toast"))
            assert not any(t.region.overlaps(status.region) for t in toasts), [t.region for t in toasts]
            await pilot.press("n")
            await pilot.pause()
            app.notify("something happened")
            await pilot.pause()
            assert "something happened" in screen_text(app), "a notice during a dialog shows in the dialog's foot"
            covered = [b.id for b in app.screen.query("Button, Input, Select, .dialog-error") for t in app.screen.query("Toast") if t.region.overlaps(b.region)]
            assert not covered, covered


class TestPolish:
    @sizes
    async def test_pause_while_an_action_waits_says_so_in_the_status_bar(self, size, scripted_events):
        app = run_screen_app(scripted_events)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            await pilot.press("z")
            await pilot.pause()
            shown = app.screen.query_one("#status").shown
            assert "WAITING FOR YOU, THEN PAUSING" in shown, shown

    async def test_raw_floats_are_rounded_in_the_proposal(self, scripted_events):
        events = [dict(e) for e in scripted_events]
        prop = [e for e in events if e["type"] == "proposal"][-1]
        prop["data"] = {**prop["data"], "action": {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 6.925000000000001}}}
        app = run_screen_app(events, pending=False)
        async with app.run_test(size=(100, 30)) as pilot:
            await settle(pilot)
            body = str(app.screen.query_one("#proposal-body").render())
            assert "6.925000000000001" not in body and "mass_g = 6.925" in body, body

    @sizes
    async def test_the_replay_footer_shows_whole_keys(self, size, recording):
        path, _ = recording
        app = replay_app(path)
        async with app.run_test(size=size) as pilot:
            await settle(pilot)
            footer = await wait_until(pilot, lambda: app.screen.query("KeyFooter FooterKey") and app.screen.query_one("KeyFooter"), what="the replay's footer")
            bottom = screen_text(app).splitlines()[-1]
            for key in footer.query("FooterKey"):
                assert key.region.right <= size[0], (key.description, key.region)
            assert "Close" in bottom or "Clos" not in bottom, bottom


class TestMemoryScreen:
    """Defect 9: no select-all or clear, stale results after a failed query, error lines cut at
    the terminal's width, 2 M rows fetched whole with no total shown."""

    async def _open(self, pilot):
        await pilot.press("f2")
        await wait_until(pilot, lambda: getattr(pilot.app.screen, "last", None) is not None, what="the first query")

    async def _run(self, pilot, sql: str):
        from textual.widgets import TextArea

        screen = pilot.app.screen
        before = screen.last
        screen.query_one(TextArea).text = sql
        await pilot.press("ctrl+r")
        await wait_until(pilot, lambda: screen.last is not before, what="the query", timeout=60)
        await pilot.pause()

    @sizes
    async def test_select_all_and_clear_the_editor(self, size, memory_bank):
        from console_snapshot_apps import memory_app
        from textual.widgets import TextArea

        app = memory_app(memory_bank)
        async with app.run_test(size=size) as pilot:
            await self._open(pilot)
            editor = app.screen.query_one(TextArea)
            await pilot.press("f7")
            assert editor.selected_text == editor.text and editor.text
            await pilot.press("ctrl+l")
            await pilot.pause()
            assert editor.text == "" and app.focused is editor

    @sizes
    async def test_a_failed_query_clears_the_old_results_and_its_error_is_shown_whole(self, size, memory_bank):
        from console_snapshot_apps import memory_app

        app = memory_app(memory_bank)
        async with app.run_test(size=size) as pilot:
            await self._open(pilot)
            table = app.screen.query_one("#results")
            assert table.row_count > 0
            await self._run(pilot, "SELECT kind, id, text, this_column_does_not_exist_in_the_experiences_table FROM experiences")
            assert table.row_count == 0 and "failed" in str(table.border_title), table.border_title
            status = app.screen.query_one("#memory-status")
            shown = " ".join(str(status.render()).split())
            assert "this_column_does_not_exist_in_the_experiences_table" in shown, shown
            assert fully_on_screen(app, status) and status.size.height * status.size.width >= len(shown), (status.size, len(shown))

    async def test_a_two_million_row_result_shows_the_first_thousand_and_the_total(self, memory_bank):
        from console_snapshot_apps import memory_app

        app = memory_app(memory_bank)
        async with app.run_test(size=(100, 30)) as pilot:
            await self._open(pilot)
            await self._run(pilot, "SELECT range AS i, range * 2 AS j FROM range(2000000)")
            table = app.screen.query_one("#results")
            assert table.row_count == 1000
            status = " ".join(str(app.screen.query_one("#memory-status").render()).split())
            assert "2,000,000 rows" in status and "first 1,000 shown" in status, status
