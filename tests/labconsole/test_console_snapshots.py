"""SVG snapshots of every screen and dialog (pytest-textual-snapshot).

Update after an intended change with ``pytest tests/labconsole --snapshot-update`` and look
at the new SVGs before committing them.
"""

from __future__ import annotations

from console_snapshot_apps import SNAPSHOT_SIZE, memory_app, replay_app, run_screen_app
from console_testkit import settle, wait_until


class TestRunScreen:
    def test_an_action_awaiting_approval(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events), terminal_size=SNAPSHOT_SIZE, run_before=settle)

    def test_raw_policy_output_on_demand(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events), press=["r"], terminal_size=SNAPSHOT_SIZE, run_before=settle)

    def test_camera_panel_hidden(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events, pending=False), press=["c"], terminal_size=SNAPSHOT_SIZE, run_before=settle)


class TestApprovalDialogs:
    def test_veto_asks_for_a_reason(self, snap_compare, scripted_events):
        async def before(pilot):
            await settle(pilot)
            await pilot.press("v")
            await pilot.press(*"dose looks large")

        assert snap_compare(run_screen_app(scripted_events), terminal_size=SNAPSHOT_SIZE, run_before=before)

    def test_edit_shows_the_action_as_json(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events), press=["e"], terminal_size=SNAPSHOT_SIZE, run_before=settle)

    def test_approve_like_this_proposes_a_rule(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events), press=["l"], terminal_size=SNAPSHOT_SIZE, run_before=settle)


class TestOtherDialogs:
    def test_new_trial(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events, pending=False), press=["n"], terminal_size=SNAPSHOT_SIZE, run_before=settle)

    def test_help(self, snap_compare, scripted_events):
        assert snap_compare(run_screen_app(scripted_events, pending=False), press=["f1"], terminal_size=SNAPSHOT_SIZE, run_before=settle)


class TestMemoryScreen:
    def test_default_query_and_a_record(self, snap_compare, memory_bank):
        async def before(pilot):
            await pilot.press("f2")
            await wait_until(pilot, lambda: pilot.app.screen.last is not None if hasattr(pilot.app.screen, "last") else False, what="the query")
            pilot.app.screen.query_one("#results").focus()
            await pilot.press("down")
            await settle(pilot)

        assert snap_compare(memory_app(memory_bank), terminal_size=SNAPSHOT_SIZE, run_before=before)


class TestReplayScreen:
    def test_at_the_injected_gate_block(self, snap_compare, recording):
        path, events = recording

        async def before(pilot):
            await wait_until(pilot, lambda: getattr(pilot.app.screen, "events", None), what="the recording")
            block = next(i for i, e in enumerate(events) if e["type"] == "gate" and not e["data"]["allowed"])
            pilot.app.screen.goto(block)
            await settle(pilot)

        assert snap_compare(replay_app(path), terminal_size=SNAPSHOT_SIZE, run_before=before)
