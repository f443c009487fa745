"""Defect 6, exploration without regret: a veto needs a reason, the last trial's memory changes
can be undone from the console after a confirmation, and a scratch bank keeps a session's
learning out of the shared bank until the person merges it.

Pilot tests on the real lab (in a thread of this process) and real DuckDB banks.
"""

from __future__ import annotations

import pytest
from console_snapshot_apps import run_screen_app
from console_testkit import Posted, fully_on_screen, ph_spec, screen_text, settle, wait_until
from textual.widgets import Input

from labconsole.app.app import LabConsoleApp
from labconsole.app.messages import ApprovalRequested, ApprovalResolved, TrialFinished
from labconsole.app.screens.confirm import ConfirmScreen
from labconsole.app.screens.veto import VetoModal
from labconsole.app.settings import ConsoleSettings

SIZES = [(80, 24), (100, 30), (160, 45)]


def _records(bank) -> list[tuple]:
    _, rows = bank.sql("SELECT id, kind, round(score, 6), text FROM experiences ORDER BY id")
    return rows


@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
async def test_a_veto_without_a_real_reason_is_refused_where_the_person_types(size, scripted_events):
    posted = Posted()
    app = run_screen_app(scripted_events)
    async with app.run_test(size=size, message_hook=posted) as pilot:
        await settle(pilot)
        await pilot.press("v")
        await pilot.pause()
        dialog = app.screen
        assert isinstance(dialog, VetoModal)
        for typed, says in (("", "say why"), ("no", "says too little")):
            dialog.query_one(Input).value = typed
            await pilot.press("enter")
            await pilot.pause()
            assert app.screen is dialog, f"{typed!r} was taken as a reason"
            error = dialog.query_one("#veto-error")
            assert says in str(error.render()) and fully_on_screen(app, error), screen_text(app)
        assert not posted.of(ApprovalResolved)
        dialog.query_one(Input).value = "dose too large for a weak buffer"
        await pilot.press("enter")
        resolved = await wait_until(pilot, lambda: posted.of(ApprovalResolved), what="the veto")
        assert resolved[0].kind == "veto" and resolved[0].reason == "dose too large for a weak buffer"


async def test_undo_puts_back_what_the_last_trial_changed_in_the_bank(memory_bank):
    """A vetoed, failed trial downvotes, decays and adds safety experience; ctrl+z, confirmed,
    leaves every record as it was before the trial."""
    from memory import ExperienceBank

    with ExperienceBank(str(memory_bank), read_only=True) as b:
        before = _records(b)
    posted = Posted()
    app = LabConsoleApp(ph_spec(max_steps=4, memory=str(memory_bank)), approval="always", settings=ConsoleSettings(lab_process=False), cursor_blink=False)
    async with app.run_test(size=(100, 30), message_hook=posted) as pilot:
        await wait_until(pilot, lambda: posted.of(ApprovalRequested), what="the first approval request", timeout=60)
        await pilot.press("v")
        await wait_until(pilot, lambda: isinstance(app.screen, VetoModal), what="the veto dialog")
        app.screen.query_one(Input).value = "probe must be rinsed before this"
        await pilot.press("enter")
        while not posted.of(TrialFinished):
            run = app.run_screen
            if app.screen is run and run.pending is not None:
                await pilot.press("a")
            await pilot.pause(0.1)
        run = app.run_screen
        await wait_until(pilot, lambda: run.memory_ops, what="the trial's memory changes")
        assert "undoes this trial's changes" in " ".join(str(e.text) for e in run.view.log._entries)
        bank = run.trials.session.bank
        assert _records(bank) != before, "the trial should have changed the bank"
        await pilot.press("ctrl+z")
        confirm = await wait_until(pilot, lambda: isinstance(app.screen, ConfirmScreen) and app.screen, what="the confirmation")
        body = str(confirm.query_one("#confirm-body").render())
        assert "DECAY" in body or "DOWNVOTE" in body or "ADD" in body, body
        assert _records(bank) != before, "nothing may change before the person confirms"
        await pilot.click("#confirm-undo")
        await wait_until(pilot, lambda: any(n.startswith("undone:") for n in app.notices), what="the undo", timeout=30)
        assert _records(bank) == before
        await pilot.press("q")


async def test_a_scratch_bank_keeps_the_session_out_of_the_bank_until_merged(memory_bank, tmp_path):
    from labconsole.app import settle_scratch
    from labconsole.scratch_bank import ScratchBank
    from memory import ExperienceBank

    with ExperienceBank(str(memory_bank), read_only=True) as b:
        before = _records(b)
    scratch = ScratchBank.start(memory_bank, tmp_path / "scratch")
    posted = Posted()
    app = LabConsoleApp(ph_spec(max_steps=3, memory=str(scratch.path)), approval="never", settings=ConsoleSettings(lab_process=False),
                        cursor_blink=False, scratch=scratch)
    async with app.run_test(size=(80, 24), message_hook=posted) as pilot:
        await wait_until(pilot, lambda: posted.of(TrialFinished), what="the trial", timeout=60)
        with ExperienceBank(str(memory_bank), read_only=True) as b:
            assert _records(b) == before and b.sql("SELECT count(*) FROM trials")[1] == [(0,)]
        await pilot.press("q")
        confirm = await wait_until(pilot, lambda: isinstance(app.screen, ConfirmScreen) and app.screen, what="the scratch question")
        body = str(confirm.query_one("#confirm-body").render())
        assert "1 trial recorded" in body, body
        for button in confirm.query("Button"):
            assert fully_on_screen(app, button), screen_text(app)
        await pilot.click("#confirm-merge")
        await pilot.pause()
    assert app.scratch_decision == "merge"
    said = settle_scratch(scratch, app.scratch_decision)
    assert said.startswith("merged"), said
    with ExperienceBank(str(memory_bank), read_only=True) as b:
        assert b.sql("SELECT count(*) FROM trials")[1] == [(1,)]


def test_a_scratch_bank_is_not_merged_over_a_bank_that_changed_meanwhile(memory_bank, tmp_path):
    from labconsole.scratch_bank import ScratchBank, ScratchError
    from memory import Experience, ExperienceBank

    scratch = ScratchBank.start(memory_bank, tmp_path / "scratch")
    with ExperienceBank(str(memory_bank)) as b:  # someone else learns meanwhile
        b.add_many([Experience(id="exp-00000000000d", kind="skill", task="ph", condition={}, payload={}, text="another record", goal_text="g")])
    with pytest.raises(ScratchError, match="changed since the scratch copy was taken"):
        scratch.merge()
    assert scratch.path.exists()
    scratch.drop()
    assert not scratch.path.exists()
    with ExperienceBank(str(memory_bank), read_only=True) as b:
        assert ("exp-00000000000d",) in b.sql("SELECT id FROM experiences")[1]
