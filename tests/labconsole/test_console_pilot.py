"""Pilot tests: the real console drives the real trial worker on the real lab.

Each test asserts on the messages the app posted (``message_hook``) first, and on what the
widgets show second. Trials are short (``max_steps``) or stopped early.
"""

from __future__ import annotations

import json

import pytest
from console_testkit import Posted, approve_until, ph_spec, wait_until
from textual.widgets import Input, TextArea

from agents.safety.approval import ApprovalRule, action_hash
from labconsole.app.app import LabConsoleApp
from labconsole.app.messages import ApprovalRequested, ApprovalResolved, PreviewReady, TrialFinished, TrialStarted
from labconsole.app.screens.rule_editor import RuleEditor
from labconsole.app.widgets.gate_log import RulesTable
from labconsole.app.widgets.lab_state import LabStatePane
from labconsole.app.widgets.proposal import ProposalPane

SIZE = (200, 50)


def _app(lab_session, approval="always", **kw) -> LabConsoleApp:
    """The console on a short pH trial. ``lab_session`` given: the lab in a thread of this
    process (fast, shared across tests); None: the default, the lab in its own process."""
    spec = ph_spec(**{k: kw.pop(k) for k in ("max_steps", "seed", "method", "memory") if k in kw})
    return LabConsoleApp(spec, approval=approval, session=lab_session, cursor_blink=False, **kw)


@pytest.fixture(params=["lab-process", "lab-thread"])
def lab(request, lab_session):
    """Both ways the console runs the lab: its own process (the default) or a thread here."""
    return None if request.param == "lab-process" else lab_session


def _requests(posted: Posted) -> list[ApprovalRequested]:
    return posted.of(ApprovalRequested)


async def test_approve_dispatches_exactly_the_approved_action_and_the_lab_state_shows_it(lab):
    posted = Posted()
    app = _app(lab)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        request = (await wait_until(pilot, lambda: _requests(posted), what="an approval request"))[0]
        await pilot.press("a")
        decision = await wait_until(pilot, lambda: [d for d in posted.events("decision") if d["data"]["by"] == "human"], what="the decision")
        dispatch = await wait_until(pilot, lambda: [d for d in posted.events("dispatch") if d["seq"] > decision[0]["seq"]], what="the dispatch")
        state = await wait_until(pilot, lambda: [s for s in posted.events("state") if s["seq"] > dispatch[0]["seq"]], what="the state update")
        # message order: request -> ApprovalResolved -> decision -> dispatch
        resolved = posted.of(ApprovalResolved)[0]
        assert posted.index(request) < posted.index(resolved)
        assert resolved.kind == "approve" and resolved.action == request.action
        assert decision[0]["data"]["kind"] == "approve"
        assert decision[0]["data"]["action_hash"] == action_hash(request.action)
        assert dispatch[0]["data"]["action"] == request.action
        assert dispatch[0]["data"]["lab_time_s"] > 0  # the lab moved
        # what the screen shows: the Lab state pane follows the dispatch's feedback
        feedback = dispatch[0]["data"]["feedback"]
        pane = app.screen.query_one(LabStatePane)
        assert pane.border_title == "Lab state"
        if request.action["action"] == "grasp" and dispatch[0]["data"]["ok"]:
            await wait_until(pilot, lambda: f"holding: {feedback['holding']}" in {str(n.label) for n in pane.root.children[0].children}, what="the Lab state pane")
        assert state[0]["data"]["A"]["holding"] == feedback.get("holding", state[0]["data"]["A"]["holding"])
        await pilot.press("q")


async def test_veto_with_a_reason_reaches_the_trial_as_a_human_veto_and_nothing_is_dispatched(lab):
    posted = Posted()
    app = _app(lab)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        request = (await wait_until(pilot, lambda: _requests(posted), what="an approval request"))[0]
        await pilot.press("v")
        await wait_until(pilot, lambda: isinstance(app.focused, Input), what="the veto dialog")
        await pilot.press(*"probe is dirty")
        await pilot.press("enter")
        veto = await wait_until(pilot, lambda: [d for d in posted.events("decision") if d["data"]["kind"] == "veto"], what="the veto decision")
        assert veto[0]["data"] == {**veto[0]["data"], "by": "human", "reason": "probe is dirty", "action": request.action}
        await wait_until(pilot, lambda: len(_requests(posted)) >= 2 or posted.of(TrialFinished), what="the next proposal")
        assert not [d for d in posted.events("dispatch") if d["data"]["action"] == request.action and d["seq"] > veto[0]["seq"] and d["step"] == veto[0]["step"]]
        await pilot.press("q")


async def test_an_edit_is_gated_again_and_the_edited_action_is_what_gets_dispatched(lab):
    posted = Posted()
    app = _app(lab)
    edited = {"action": "wait", "args": {"duration_s": 2.0}}
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: _requests(posted), what="an approval request")
        await pilot.press("e")
        editor = await wait_until(pilot, lambda: app.screen.query(TextArea).first() if app.screen.query(TextArea) else None, what="the edit dialog")
        editor.text = json.dumps(edited)
        await pilot.press("ctrl+s")
        decision = await wait_until(pilot, lambda: [d for d in posted.events("decision") if d["data"]["kind"] == "edit"], what="the edit decision")
        assert decision[0]["data"]["action"] == edited
        assert decision[0]["data"]["regated"]["allowed"] is True  # the gate saw the edit itself
        gates = [g for g in posted.events("gate") if g["step"] == decision[0]["step"]]
        assert len(gates) == 2  # once for the proposal, once for the edit
        dispatch = await wait_until(pilot, lambda: [d for d in posted.events("dispatch") if d["step"] == decision[0]["step"]], what="the dispatch")
        assert dispatch[0]["data"]["action"] == edited and dispatch[0]["data"]["lab_time_s"] >= 2.0
        await pilot.press("q")


async def test_an_invalid_edit_is_refused_in_the_dialog_and_nothing_is_decided(lab_session):
    posted = Posted()
    app = _app(lab_session)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: _requests(posted), what="an approval request")
        await pilot.press("e")
        editor = await wait_until(pilot, lambda: app.screen.query(TextArea).first() if app.screen.query(TextArea) else None, what="the edit dialog")
        editor.text = '{"action": "teleport", "args": {}}'
        await pilot.press("ctrl+s")
        await pilot.pause(0.2)
        assert "unknown action 'teleport'" in str(app.screen.query_one("#edit-error").render())
        assert not posted.of(ApprovalResolved)
        await pilot.press("escape")
        await pilot.press("q")


async def test_switching_the_mode_live_lets_rules_decide_the_next_actions(lab_session):
    posted = Posted()
    app = _app(lab_session)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: _requests(posted), what="an approval request")
        await pilot.press("m")  # always -> risky
        assert app.screen.live.mode == "risky"
        assert "approval risky" in str(app.screen.query_one("#status").render())
        await pilot.press("a")
        by_rule = await wait_until(pilot, lambda: [d for d in posted.events("decision") if d["data"]["by"].startswith("rule:")], what="a rule's decision")
        assert by_rule[0]["data"]["kind"] == "approve"
        app.screen.live.stop()
        await pilot.press("q")


async def test_approve_like_this_adds_a_visible_rule_that_then_decides_the_same_kind_of_action(lab_session):
    posted = Posted()
    ask_everything = [ApprovalRule("ask-any", "ask", "*", note="test: a person sees every action")]
    app = _app(lab_session, approval="risky", approval_rules=ask_everything, max_steps=40)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        request = (await wait_until(pilot, lambda: _requests(posted), what="an approval request"))[0]
        await pilot.press("l")
        await wait_until(pilot, lambda: isinstance(app.screen, RuleEditor), what="the rule editor")
        await pilot.press("ctrl+s")
        resolved = await wait_until(pilot, lambda: posted.of(ApprovalResolved), what="the approval")
        assert resolved[0].kind == "approve"
        rules = app.run_screen.live.rules
        like = next(r for r in rules if r.id == "like-1")
        assert like.effect == "allow" and like.action == request.action["action"] and like.over == ("ask-any",)
        table = app.run_screen.query_one(RulesTable)
        assert "like-1" in [table.get_row_at(i)[0] for i in range(table.row_count)]
        # the same kind of action is now decided by the new rule, without asking
        same = await approve_until(pilot, app, lambda: [d for d in posted.events("decision") if d["data"]["action"]["action"] == like.action and d["data"]["by"] == "rule:like-1"] or posted.of(TrialFinished), what="a decision by rule:like-1")
        assert not isinstance(same[0], TrialFinished), "the trial ended before proposing the same kind of action again"
        app.screen.live.stop()
        await pilot.press("q")


async def test_preview_runs_the_pending_action_on_a_copy_and_leaves_the_lab_untouched(lab):
    posted = Posted()
    app = _app(lab)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        request = (await wait_until(pilot, lambda: _requests(posted), what="an approval request"))[0]
        asked_at = posted.events("gate")[-1]["t_lab"]
        await pilot.press("p")
        ready = (await wait_until(pilot, lambda: posted.of(PreviewReady), what="the preview"))[0]
        assert ready.action_hash == action_hash(request.action)
        p = ready.prediction
        assert p.error is None and p.action == request.action
        assert p.lab_time_s > 0 or not p.ok
        assert app.screen.query_one(ProposalPane).prediction is p
        # the real lab did not move: the approved action starts where the request was made
        await pilot.press("a")
        dispatch = (await wait_until(pilot, lambda: posted.events("dispatch"), what="the dispatch"))[0]
        assert dispatch["t_lab"] - dispatch["data"]["lab_time_s"] == pytest.approx(asked_at, abs=1e-3)
        await pilot.press("q")


async def test_pause_takes_effect_at_the_next_checkpoint_resume_continues_and_stop_ends_the_trial(lab):
    # Paced at 30x: at max speed a whole pH trial can end between the resume and the stop key
    # (it did on a CI run), and then there is nothing left to stop.
    posted = Posted()
    app = _app(lab, approval="never", max_steps=60, speed=30.0)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: posted.events("trial.start"), what="the trial")
        await pilot.press("z")
        paused = await wait_until(pilot, lambda: [e for e in posted.events("log") if e["data"]["name"] == "trial.pause"], what="the pause")
        checkpoints = posted.events("checkpoint")
        assert checkpoints and checkpoints[-1]["seq"] < paused[0]["seq"]
        await pilot.pause(0.4)
        assert not [e for e in posted.events("dispatch") if e["seq"] > paused[0]["seq"]]
        assert app.screen.state_text == "PAUSED"
        await pilot.press("z")
        await wait_until(pilot, lambda: [e for e in posted.events("dispatch") if e["seq"] > paused[0]["seq"]], what="dispatches after resuming")
        await pilot.press("x")
        finished = (await wait_until(pilot, lambda: posted.of(TrialFinished), timeout=10, what="the stop"))[0]
        assert finished.error is None and "stopped from the console" in finished.result["report"]
        assert app.screen.state_text == "STOPPED"
        await pilot.press("q")


async def test_new_trial_dialog_starts_the_trial_it_describes(lab_session):
    posted = Posted()
    app = _app(lab_session, approval="never", max_steps=3)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: posted.of(TrialFinished), what="the first trial")
        await pilot.press("n")
        seed = await wait_until(pilot, lambda: app.screen.query("#nt-seed").first() if app.screen.query("#nt-seed") else None, what="the dialog")
        seed.value = "3"
        app.screen.query_one("#nt-max-steps", Input).value = "2"
        app.screen.query_one("#nt-method").value = "inner"
        await pilot.press("ctrl+s")
        starts = await wait_until(pilot, lambda: len(posted.events("trial.start")) >= 2 and posted.events("trial.start"), what="the second trial")
        assert posted.of(TrialStarted)[-1].spec.seed == 3
        assert starts[-1]["data"]["seed"] == 3 and starts[-1]["data"]["method"] == "inner"
        await wait_until(pilot, lambda: len(posted.of(TrialFinished)) >= 2, what="the second trial's end")
        await pilot.press("q")


async def test_the_ui_answers_keys_while_the_lab_runs_in_its_worker(lab):
    """A key's effect shows while the trial is busy (at 30x real time, slow enough that it cannot end first)."""
    posted = Posted()
    app = _app(lab, approval="never", max_steps=60, speed=30.0)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: len(posted.events("dispatch")) >= 2, what="the trial running")
        pane = app.screen.query_one(ProposalPane)
        for _ in range(4):
            before = pane.show_raw
            await pilot.press("r")
            assert pane.show_raw is not before and pane.border_subtitle == ("raw: on" if pane.show_raw else "raw: off")
        assert not app.screen.live.finished  # still running: the keys did not wait for the lab
        app.screen.live.stop()
        await pilot.press("q")


async def test_memory_screen_queries_the_bank_the_lab_process_writes(tmp_path):
    posted = Posted()
    bank = tmp_path / "bank.duckdb"
    app = _app(None, approval="never", max_steps=3, memory=str(bank))
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await wait_until(pilot, lambda: posted.of(TrialFinished), what="the trial")
        await pilot.press("f2")
        from labconsole.app.screens.memory import QueryFinished

        await wait_until(pilot, lambda: posted.of(QueryFinished), what="the default query")
        app.screen.query_one(TextArea).text = "SELECT trial_id, count(*) AS steps FROM steps GROUP BY trial_id"
        await pilot.press("ctrl+r")
        q = await wait_until(pilot, lambda: len(posted.of(QueryFinished)) >= 2 and posted.of(QueryFinished)[-1], what="the query")
        assert q.error is None
        assert q.rows == [(posted.events("trial.start")[0]["data"]["trial_id"], 3)]
        await pilot.press("q")
