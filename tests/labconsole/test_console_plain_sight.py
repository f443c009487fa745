"""The outcome and the state in plain sight: the status bar's result, readable Events lines, the
Proposal pane after an edit, a compact layout at 100x30 (Pilot tests and SVG snapshots)."""

from __future__ import annotations

import copy
import json
from typing import Any

from console_snapshot_apps import run_screen_app
from console_testkit import settle, wait_until

from labconsole.event_text import outcome_text, summarise
from labconsole.app.widgets.event_log import EventLog
from labconsole.app.widgets.key_footer import KeyFooter
from labconsole.app.widgets.status_bar import StatusBar

COMPACT = (100, 30)


def _end(events: list[dict[str, Any]], success: bool, ph: float) -> list[dict[str, Any]]:
    last = events[-1]
    end = {"type": "trial.end", "trial_id": last["trial_id"], "seq": last["seq"] + 1, "step": last["step"], "t_lab": last["t_lab"] + 1, "t_wall": last["t_wall"] + 1,
           "data": {"trial_id": last["trial_id"], "task": "ph", "method": "labevolver", "policy": "planner", "seed": 2, "success": success, "additions": 4,
                    "gate_intercepts": 0, "lab_time_s": 612.0, "wall_time_s": 9.0, "final": {"ph": ph, "ec_us_cm": 230.0}, "steps": 41, "vetoes": 0,
                    "memory_changes": 2, "lab_profile_id": "lab-1:0:t0", "recording": None, "report": ""}}
    return [*events, end]


async def test_the_status_bar_shows_success_with_the_final_ph_and_additions(scripted_events):
    app = run_screen_app(_end(scripted_events, True, 5.04), pending=False)
    async with app.run_test(size=(160, 45)) as pilot:
        await settle(pilot)
        shown = app.screen.query_one(StatusBar).shown
        assert shown.startswith(" SUCCESS pH 5.04 in 4 additions "), shown


async def test_the_status_bar_says_why_a_trial_failed(scripted_events):
    app = run_screen_app(_end(scripted_events, False, 6.21), pending=False)
    async with app.run_test(size=(160, 45)) as pilot:
        await settle(pilot)
        shown = app.screen.query_one(StatusBar).shown
        assert shown.startswith(" FAILED: pH 6.21, wanted pH 5.00 +- 0.20 after 41 steps "), shown


def test_outcome_of_an_error_is_its_first_line():
    assert outcome_text(None, error="BankError: b.duckdb is damaged\nTraceback ...") == "FAILED: BankError: b.duckdb is damaged"


def test_events_are_readable_lines_not_python_dicts(scripted_events):
    lines = [summarise(e) for e in scripted_events if e["type"] == "dispatch"]
    assert lines and not any("{" in line or "'" in line for line in lines), lines
    assert "measure beaker (ph, ec) -> ok: pH 7.32, EC 227 uS/cm (30.2 s)" in lines
    assert "grasp tube_acid -> ok: holding tube_acid (4.8 s)" in lines


async def test_after_an_edit_the_proposal_pane_shows_what_was_dispatched(scripted_events):
    prop = [e for e in scripted_events if e["type"] == "proposal"][-1]
    edited = copy.deepcopy(prop["data"]["action"])
    edited["args"]["mass_g"] = 12.0
    decision = {**prop, "type": "decision", "seq": scripted_events[-1]["seq"] + 1,
                "data": {"kind": "edit", "by": "human", "action": edited, "action_hash": "x", "reason": ""}}
    app = run_screen_app([*scripted_events, decision], pending=False)
    async with app.run_test(size=(160, 45)) as pilot:
        await settle(pilot)
        body = str(app.screen.query_one("#proposal-body").render())
        assert "EDITED by human: this is what was sent" in body
        assert "mass_g = 12.0  (proposed 0.469)" in body, body


async def test_at_100x30_status_bar_and_footer_are_whole_words(scripted_events):
    app = run_screen_app(scripted_events)
    async with app.run_test(size=COMPACT) as pilot:
        await settle(pilot)
        assert app.screen.has_class("-compact")
        shown = app.screen.query_one(StatusBar).shown
        assert len(shown) <= COMPACT[0] - 2 and "approval risky" in shown and "…" not in shown, shown
        footer = app.screen.query_one(KeyFooter)
        keys = [k.description for k in footer.query("FooterKey")]
        assert {"Approve", "Veto", "Edit", "Preview", "Help", "Quit"} <= set(keys), keys
        assert sum(len(k) + 4 for k in keys) <= COMPACT[0]
        plot = app.screen.query_one("#plot-ph")
        assert plot.size.width >= 30 and plot.size.height >= 5  # a third of the width, not a tenth


async def test_event_lines_rewrap_to_the_pane_width(scripted_events):
    app = run_screen_app(scripted_events)
    async with app.run_test(size=COMPACT) as pilot:
        await settle(pilot)
        log = app.screen.query_one(EventLog)
        texts = ["".join(seg.text for seg in line._segments) for line in log.lines]
        assert any(t.rstrip().endswith("dispatch grasp tube_acid -> ok: holding tube_acid (4.8 s)") for t in texts), texts[-4:]


def test_the_new_trial_dialog_refuses_goal_values_like_the_cli():
    import pytest

    from labconsole.app.screens.new_trial import build_spec

    for fields, says in (({"task": "ph", "target": "15"}, "is not a pH"), ({"task": "ph", "tolerance": "-1"}, "pH tolerance -1.0"),
                         ({"task": "pour", "mass": "-5"}, "target mass -5.0 g"), ({"task": "pour", "liquid": "mercury"}, "mercury")):
        with pytest.raises(ValueError, match=says):
            build_spec(fields)


class TestCompactLayout:
    def test_run_screen_at_100x30(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events), terminal_size=COMPACT, run_before=settle)

    def test_help_at_100x30(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events, pending=False), press=["f1"], terminal_size=COMPACT, run_before=settle)

    def test_help_at_200x50(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events, pending=False), press=["f1"], terminal_size=(200, 50), run_before=settle)

    def test_run_screen_at_80x24(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events), terminal_size=(80, 24), run_before=settle)

    def test_new_trial_with_an_error_at_80x24(self, snap_compare, scripted_events):
        async def before(pilot):
            await settle(pilot)
            await pilot.press("n")
            await settle(pilot)
            pilot.app.screen.query_one("#nt-target").value = "15"
            await pilot.press("ctrl+s")
            # The plan is worked out after the form has been still for a moment (a timer).
            await wait_until(pilot, lambda: "no plan until the form is right" in str(pilot.app.screen.query_one("#nt-plan-body").render()),
                             what="the plan pane's verdict on the form")
            await settle(pilot)

        assert snap_compare(run_screen_app(scripted_events, pending=False), terminal_size=(80, 24), run_before=before)

    def test_a_finished_trial_at_100x30(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(_end(scripted_events, True, 5.04), pending=False), terminal_size=COMPACT, run_before=settle)


def test_a_sql_syntax_error_is_reported_as_a_syntax_error():
    from labconsole.app.sql_errors import sql_error_text
    from memory import BankError
    from memory.readonly import check_query

    import pytest

    with pytest.raises(BankError) as exc:
        check_query("SELEC * FROM experiences")
    text = sql_error_text(str(exc.value))
    assert text.startswith('syntax error at or near "SELEC" (line 1)') and "only reads" not in text
    with pytest.raises(BankError) as exc:
        check_query("DELETE FROM experiences")
    assert sql_error_text(str(exc.value)).startswith("the Memory screen only reads: DELETE is not a query")


async def test_the_memory_screen_shows_a_syntax_error_as_one(memory_bank):
    from textual.widgets import TextArea

    from console_snapshot_apps import memory_app

    app = memory_app(memory_bank)
    async with app.run_test(size=(160, 45)) as pilot:
        await pilot.press("f2")
        screen = await wait_until(pilot, lambda: getattr(app.screen, "last", None) is not None and app.screen, what="the first query")
        screen.query_one(TextArea).text = "SELECT * FRM experiences"
        await pilot.press("ctrl+r")
        await settle(pilot)  # refused before it runs, or run in a worker: either way settled
        status = str(app.screen.query_one("#memory-status").render())
        assert "syntax error at or near" in status and "only reads" not in status, status


async def test_screenshot_says_where_it_saved_when_downloads_is_missing(scripted_events, tmp_path, monkeypatch):
    from labconsole.app.commands import take_screenshot

    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # a home without ~/Downloads
    monkeypatch.chdir(tmp_path)
    app = run_screen_app(scripted_events, pending=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await settle(pilot)
        path = take_screenshot(app)
        await pilot.pause()
        assert path is not None and path.parent == tmp_path and path.read_text().startswith("<svg")
        notes = app.notices
        assert any(f"saved {path}" in m and "there is no" in m and "Downloads folder" in m for m in notes), notes
        assert take_screenshot(app, tmp_path / "nodir") is None
        await pilot.pause()
        assert any("could not save the screenshot" in m for m in app.notices)


async def test_the_palette_screenshot_is_ours(scripted_events):
    app = run_screen_app(scripted_events, pending=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await settle(pilot)
        shots = [c for c in app.get_system_commands(app.screen) if c.title == "Screenshot"]
        assert len(shots) == 1 and "say where" in shots[0].help


def test_the_chemistry_model_flags_an_edit_far_past_the_goal_and_not_a_small_one(scripted_events):
    from labconsole.app.edit_check import edit_warning

    state = [e for e in scripted_events if e["type"] == "state"][-1]["data"]
    goal = scripted_events[0]["data"]["goal"]
    proposed = [e for e in scripted_events if e["type"] == "proposal"][-1]["data"]["action"]
    grams = proposed["args"]["mass_g"]
    edit = lambda g: {"action": "dispense", "args": {"reagent": "HCl", "mass_g": g}}  # noqa: E731
    assert edit_warning(proposed, edit(grams), state, goal) is None
    assert edit_warning(proposed, edit(grams * 1.2), state, goal) is None
    warning = edit_warning(proposed, edit(12.0), state, goal)
    assert warning and "12 g HCl takes pH 7.32 to about" in warning and "the goal is pH 5.00" in warning


async def test_the_edit_dialog_flags_a_far_edit_before_it_is_sent(scripted_events):
    from textual.widgets import TextArea

    from labconsole.app.screens.edit import EditModal

    app = run_screen_app(scripted_events)
    async with app.run_test(size=(160, 45)) as pilot:
        await settle(pilot)
        await pilot.press("e")
        await pilot.pause()
        modal = app.screen
        assert isinstance(modal, EditModal)
        modal.query_one(TextArea).text = '{"action": "dispense", "args": {"reagent": "HCl", "mass_g": 12.0}}'
        await pilot.pause()
        assert "far beyond what the agent's chemistry model expects" in str(modal.query_one("#edit-check").render())
        await pilot.press("ctrl+s")
        await pilot.pause()
        assert app.screen is modal and "ctrl+s again sends it anyway" in str(modal.query_one("#edit-error").render())
        await pilot.press("f5")  # a scripted trial has no lab to copy
        await settle(pilot)
        assert "preview needs the live lab" in str(modal.query_one("#edit-preview").render())
        await pilot.press("ctrl+s")
        await pilot.pause()
        assert not isinstance(app.screen, EditModal)


async def test_preview_works_on_an_edited_action(lab_session):
    from textual.widgets import TextArea

    from console_testkit import Posted, ph_spec, wait_until
    from labconsole.app.app import LabConsoleApp
    from labconsole.app.messages import ApprovalRequested, PreviewReady
    from labconsole.app.screens.edit import EditModal
    from agents.safety.approval import action_hash

    posted = Posted()
    app = LabConsoleApp(ph_spec(max_steps=12), approval="always", session=lab_session, cursor_blink=False)
    async with app.run_test(size=(160, 45), message_hook=posted) as pilot:
        await wait_until(pilot, lambda: posted.of(ApprovalRequested), what="an approval request")
        await pilot.press("e")
        await pilot.pause()
        edited = {"action": "wait", "args": {"duration_s": 2}}
        app.screen.query_one(TextArea).text = json.dumps(edited)
        await pilot.press("f5")
        ready = (await wait_until(pilot, lambda: posted.of(PreviewReady), what="the preview"))[0]
        assert ready.action_hash == action_hash(edited) and ready.prediction.action == edited
        await pilot.pause()
        assert isinstance(app.screen, EditModal)
        assert "predicted on a copy of the lab" in str(app.screen.query_one("#edit-preview").render())
        await pilot.press("escape")
        await pilot.press("q")


def test_a_trial_error_in_the_events_pane_is_the_message_not_a_traceback():
    from labconsole.app.widgets.event_log import readable_error

    text = ("the trial stopped with an error:\nBankError: cannot open experience bank notdb.txt: IO Error: The file \"notdb.txt\" exists, "
            "but it is not a valid DuckDB database file!\nTraceback (most recent call last):\n  File \"x.py\", line 1, in <module>\nBankError: ...")
    shown = readable_error(text)
    assert "Traceback" not in shown and "notdb.txt is not an experience bank" in shown and shown.startswith("the trial stopped with an error:")
