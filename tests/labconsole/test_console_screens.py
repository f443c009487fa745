"""Pilot tests of the Memory and Replay screens, help, keymap, palette and themes."""

from __future__ import annotations

from console_testkit import Posted, wait_until
from textual.widgets import OptionList, TextArea

from labconsole.app.app import LabConsoleApp
from labconsole.app.example_queries import EXAMPLE_QUERIES
from labconsole.app.messages import ApprovalResolved
from labconsole.app.model import fold
from labconsole.app.screens.help import HelpScreen
from labconsole.app.screens.memory import MemoryScreen, QueryFinished, RecordLoaded
from labconsole.app.screens.replay import RecordingLoaded, ReplayScreen
from labconsole.app.settings import ConsoleSettings
from labconsole.app.widgets.gate_log import GateLog
from labconsole.app.widgets.lab_state import LabStatePane

SIZE = (160, 48)


def _pending(events):
    prop = [e for e in events if e["type"] == "proposal"][-1]
    return prop["data"]["action"], {"step": prop["step"], "routed_by": "rule:ask-dispense"}


# ---------------------------------------------------------------------------------------- memory

async def test_memory_screen_runs_sql_on_the_bank_and_shows_a_record_with_its_history(memory_bank):
    posted = Posted()
    app = LabConsoleApp(None, memory=str(memory_bank), cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await pilot.press("f2")
        first = (await wait_until(pilot, lambda: posted.of(QueryFinished), what="the default query"))[0]
        assert isinstance(app.screen, MemoryScreen)
        assert first.error is None and "id" in first.columns
        ids = {row[first.columns.index("id")] for row in first.rows}
        assert ids == {"exp-00000000000a", "exp-00000000000b", "exp-00000000000c"}
        editor = app.screen.query_one(TextArea)
        editor.text = "SELECT id, kind, score FROM experiences WHERE id = 'exp-00000000000b'"
        await pilot.press("ctrl+r")
        q = await wait_until(pilot, lambda: len(posted.of(QueryFinished)) >= 2 and posted.of(QueryFinished)[-1], what="the typed query")
        assert q.rows == [("exp-00000000000b", "skill", 0.5)]
        app.screen.query_one("#results").focus()
        record = (await wait_until(pilot, lambda: posted.of(RecordLoaded), what="the record"))[-1]
        assert record.exp_id == "exp-00000000000b" and record.record["kind"] == "skill"
        assert [h["op"] for h in record.history] == ["ADD", "DOWNVOTE"]
        assert "DOWNVOTE" in str(app.screen.query_one("#record-body").render())
        await pilot.press("f2")
        assert not isinstance(app.screen, MemoryScreen)
        await pilot.press("q")


async def test_memory_screen_runs_a_saved_example_and_refuses_to_write(memory_bank):
    posted = Posted()
    app = LabConsoleApp(None, memory=str(memory_bank), cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await pilot.press("f2")
        await wait_until(pilot, lambda: posted.of(QueryFinished), what="the default query")
        examples = app.screen.query_one(OptionList)
        examples.focus()
        examples.highlighted = 1
        await pilot.press("enter")
        q = await wait_until(pilot, lambda: len(posted.of(QueryFinished)) >= 2 and posted.of(QueryFinished)[-1], what="the example")
        assert q.query == EXAMPLE_QUERIES[1][1] and q.error is None and q.columns[:2] == ["kind", "id"]
        app.screen.query_one(TextArea).text = "DELETE FROM experiences"
        await pilot.press("ctrl+r")
        await pilot.pause(0.3)
        assert len(posted.of(QueryFinished)) == 2
        assert "only reads" in str(app.screen.query_one("#memory-status").render())
        await pilot.press("escape")
        await pilot.press("q")


async def test_memory_screen_without_a_bank_says_how_to_give_one():
    posted = Posted()
    app = LabConsoleApp(None, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await pilot.press("f2")
        q = (await wait_until(pilot, lambda: posted.of(QueryFinished), what="the query"))[0]
        assert "--memory PATH" in q.error
        await pilot.press("q")


# ---------------------------------------------------------------------------------------- replay

async def test_replay_steps_through_a_recording_in_the_run_screens_panes(recording):
    path, events = recording
    posted = Posted()
    app = LabConsoleApp(replay=path, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        loaded = (await wait_until(pilot, lambda: posted.of(RecordingLoaded), what="the recording"))[0]
        assert loaded.error is None and len(loaded.events) == len(events)
        screen = app.screen
        assert isinstance(screen, ReplayScreen)
        assert screen.cursor == max(i for i, e in enumerate(events) if e["step"] == 0)  # the end of step 0
        for _ in range(3):
            await pilot.press("right")
        assert events[screen.cursor]["step"] == 3 and events[screen.cursor + 1]["step"] == 4
        expected = fold(events[: screen.cursor + 1])
        assert screen.model.state == expected.state and screen.model.proposal == expected.proposal
        holding = expected.state["A"]["holding"]
        assert f"holding: {holding}" in {str(n.label) for n in screen.query_one(LabStatePane).root.children[0].children}
        await pilot.press("end")
        assert screen.cursor == len(events) - 1
        assert any("BLOCK" in line.text for line in screen.query_one(GateLog).lines)
        await pilot.press("left")
        assert events[screen.cursor]["step"] == events[-1]["step"] - 1
        await pilot.press("home")
        assert screen.cursor == 0
        await pilot.press("full_stop")
        assert screen.cursor == 1
        await pilot.press("q")


async def test_replay_play_advances_by_lab_time(recording):
    path, events = recording
    posted = Posted()
    app = LabConsoleApp(replay=path, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: posted.of(RecordingLoaded), what="the recording")
        screen = app.screen
        start = screen.cursor
        await pilot.press("left_square_bracket")  # 100x -> 30x: the fixture lasts 79 s of lab time
        assert screen.speed == 30.0
        await pilot.press("space")
        await wait_until(pilot, lambda: screen.cursor > start + 3, timeout=10, what="playback")
        await pilot.press("space")
        assert not screen.playing
        assert screen.cursor < len(events) - 1
        await pilot.press("q")


async def test_replay_of_a_missing_or_damaged_file_says_what_is_wrong(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    posted = Posted()
    app = LabConsoleApp(replay=bad, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        loaded = (await wait_until(pilot, lambda: posted.of(RecordingLoaded), what="the load"))[0]
        assert loaded.error
        assert app.screen.query_one("#status").render() and app.screen.error
        await pilot.press("q")


# ---------------------------------------------------------------------------------------- keys, help, palette, themes

async def test_a_remapped_key_approves_by_its_binding_id(scripted_events):
    posted = Posted()
    settings = ConsoleSettings(keymap={"approval.approve": "y"})
    from console_testkit import ph_spec

    app = LabConsoleApp(ph_spec(seed=2), settings=settings, script=scripted_events, script_pending=_pending(scripted_events), cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: app.screen.pending is not None, what="the pending action")
        await pilot.press("a")  # no longer bound
        await pilot.pause(0.1)
        assert not posted.of(ApprovalResolved)
        await pilot.press("y")
        resolved = await wait_until(pilot, lambda: posted.of(ApprovalResolved), what="the approval")
        assert resolved[0].kind == "approve"
        await pilot.press("q")


async def test_help_lists_every_binding_with_its_id_and_the_remapped_keys(scripted_events):
    from console_testkit import ph_spec

    from labconsole.app.keys import key_rows

    settings = ConsoleSettings(keymap={"approval.veto": "n"})
    app = LabConsoleApp(ph_spec(seed=2), settings=settings, script=scripted_events, cursor_blink=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("f1")
        assert isinstance(app.screen, HelpScreen)
        table = app.screen.query_one("#help-keys")
        rows = [table.get_row_at(i) for i in range(table.row_count)]
        assert {r[2] for r in rows} == {r.id for r in key_rows(LabConsoleApp.binding_sources())}
        assert next(r for r in rows if r[2] == "approval.veto")[1] == "n"
        await pilot.press("escape")
        assert not isinstance(app.screen, HelpScreen)
        await pilot.press("q")


async def test_the_command_palette_switches_the_approval_mode(scripted_events):
    from console_testkit import ph_spec

    app = LabConsoleApp(ph_spec(seed=2), approval="risky", script=scripted_events, cursor_blink=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("ctrl+p")
        await pilot.pause(0.2)
        await pilot.press(*"Approval mode: never")
        await pilot.pause(0.5)
        await pilot.press("enter")
        await wait_until(pilot, lambda: app.run_screen.live.mode == "never", timeout=5, what="the mode switch")
        await pilot.press("q")


async def test_themes_come_from_settings_and_cycle_with_a_key(scripted_events):
    from console_testkit import ph_spec

    app = LabConsoleApp(ph_spec(seed=2), settings=ConsoleSettings(theme="labevolver-light"), script=scripted_events, cursor_blink=False)
    async with app.run_test(size=SIZE) as pilot:
        assert app.theme == "labevolver-light"
        await pilot.press("f4")
        assert app.theme != "labevolver-light"
        await pilot.press("q")
