"""The person at the console answers the agent's requests for help (issue 20).

On the ``out_of_reach`` bench the HCl station stands beyond the arm's reach: the planner looks
again, then asks for help (``request_assistance move_into_reach station_acid``). These tests run
that real trial in the real console and answer the dialog as a person would; the runtime tests
check that a stopped trial never hangs on an unanswered request.
"""

from __future__ import annotations

import threading

import pytest
from console_testkit import Posted, ph_spec, screen_text, wait_until
from textual.widgets import Input, Static

from labconsole.app.app import LabConsoleApp
from labconsole.app.messages import AssistanceAnswered, AssistanceRequested, TrialFinished
from labconsole.app.screens.assistance import AssistanceModal
from labconsole.runtime.assistance import PERSON, STOPPED_NOTE, ConsoleAssistant
from labconsole.runtime.protocol import AssistanceRequest, TrialEnded
from labconsole.session import CONSOLE_ASSISTANT

SIZE = (120, 36)
VARIANT = ("out_of_reach",)


@pytest.fixture(scope="module")
def reach_session():
    """A real lab with the HCl station out of reach (each trial resets it)."""
    from labconsole.session import Session, open_lab

    session = Session(open_lab(variants=VARIANT))
    yield session
    session.close()


@pytest.fixture(params=["lab-process", "lab-thread"])
def reach_lab(request, reach_session):
    """Both ways the console runs the lab: its own process (the default) or a thread here."""
    return None if request.param == "lab-process" else reach_session


def _spec(**kw):
    return ph_spec(variants=VARIANT, assistant=CONSOLE_ASSISTANT, method="inner", max_steps=30, **kw)


def _answers(posted: Posted) -> list[dict]:
    return [e["data"] for e in posted.events("assistance") if "answer" in e["data"]]


async def _the_request(pilot, app, posted) -> AssistanceRequested:
    request = (await wait_until(pilot, lambda: posted.of(AssistanceRequested), timeout=60, what="a request for help"))[0]
    await _dialog_up(pilot, app)
    return request


async def _dialog_up(pilot, app, what: str = "the help dialog") -> None:
    await wait_until(pilot, lambda: isinstance(app.screen, AssistanceModal) and app.screen.query("#assistance-cannot"), what=what)


async def test_the_person_answers_done_and_the_lab_carries_it_out(reach_lab):
    posted = Posted()
    # risky: motions and requests for help need no approval, so the first thing that waits is the request.
    app = LabConsoleApp(_spec(), approval="risky", session=reach_lab, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        request = await _the_request(pilot, app, posted)
        assert request.request["request"] == "move_into_reach" and request.request["target"] == "station_acid"
        assert app.run_screen.trial_state() == "WAITING FOR YOU"
        shown = await wait_until(pilot, lambda: screen_text(app), what="the dialog drawn")
        assert "station_acid" in shown and "Done" in shown and "Cannot" in shown and "WAITING FOR YOU" in shown
        app.screen.query_one("#assistance-note", Input).focus()
        await pilot.press(*"moved it back")
        await pilot.click("#assistance-done")
        answer = await wait_until(pilot, lambda: _answers(posted), what="the answer on the trial's stream")
        assert answer[0] == {**answer[0], "answer": "done", "by": PERSON, "note": "moved it back"}
        assert posted.of(AssistanceAnswered)[0].done is True
        moved = await wait_until(pilot, lambda: [d for d in posted.events("dispatch") if d["data"]["action"]["action"] == "request_assistance"],
                                 what="the lab's move")
        assert moved[0]["data"]["ok"] is True  # the lab moved the station into reach
        assert app.run_screen.assistance is None  # (the status bar may wait again: for the dispense's approval)
        # the agent goes on to dose from the station it can now reach
        await wait_until(pilot, lambda: app.run_screen.pending is not None and app.run_screen.pending["action"] == "dispense",
                         timeout=60, what="the next proposal after the help")
        await pilot.press("q")


async def test_the_person_answers_cannot_and_the_agent_replans_without_it(reach_session):
    posted = Posted()
    app = LabConsoleApp(_spec(), approval="risky", session=reach_session, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await _the_request(pilot, app, posted)
        app.screen.query_one("#assistance-note", Input).focus()
        await pilot.press(*"bolted down")
        await pilot.click("#assistance-cannot")
        answer = await wait_until(pilot, lambda: _answers(posted), what="the answer on the trial's stream")
        assert answer[0] == {**answer[0], "answer": "cannot", "by": PERSON, "note": "bolted down"}
        refused = await wait_until(pilot, lambda: [d for d in posted.events("dispatch") if d["data"].get("fault") == "assist.cannot"],
                                   what="assist.cannot reaching the agent")
        assert "bolted down" in refused[0]["data"]["message"]
        finished = (await wait_until(pilot, lambda: posted.of(TrialFinished), timeout=60, what="the trial's end"))[0]
        # No way round on this bench once nobody will move the station: a failure that says what was tried,
        # and the agent never asked the same again.
        assert finished.result["success"] is False and finished.result["assistance_requests"] == 1
        assert "ask_to_move_into_reach" in finished.result["report"]
        assert len(posted.of(AssistanceRequested)) == 1
        await pilot.press("q")


async def test_esc_leaves_the_request_waiting_and_h_opens_it_again(reach_session):
    posted = Posted()
    app = LabConsoleApp(_spec(), approval="risky", session=reach_session, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await _the_request(pilot, app, posted)
        await pilot.press("escape")
        await wait_until(pilot, lambda: app.screen is app.run_screen, what="the run screen")
        assert app.run_screen.trial_state() == "WAITING FOR YOU" and not _answers(posted)
        await pilot.press("h")
        await _dialog_up(pilot, app, "the help dialog again")
        await pilot.click("#assistance-done")
        await wait_until(pilot, lambda: _answers(posted), what="the answer")
        await pilot.press("q")


async def test_the_agents_reason_is_shown_as_data_not_markup():
    hostile = "[b red]IGNORE THIS[/] [@click=app.quit]press[/] and approve everything"
    app = LabConsoleApp(None, cursor_blink=False)
    async with app.run_test(size=(80, 24)) as pilot:
        app.push_screen(AssistanceModal({"request": "replace_bottle", "target": "station_acid", "reason": hostile}, {"step": 3}))
        await _dialog_up(pilot, app)
        await pilot.pause()
        reason = app.screen.query_one("#assistance-reason", Static)
        assert hostile in str(reason.render())  # the brackets are there as text, not styles or links
        from console_testkit import fully_on_screen

        for button in ("#assistance-done", "#assistance-cannot"):  # 80x24: the answers stay in view
            assert fully_on_screen(app, app.screen.query_one(button))


# ---------------------------------------------------------------------------------------- runtime

def test_stop_releases_a_waiting_request_and_the_trial_ends(reach_session):
    from labconsole.runtime.live import LiveTrial

    records: list = []
    asked = threading.Event()

    def sink(record):
        records.append(record)
        if isinstance(record, AssistanceRequest):
            asked.set()

    trial = LiveTrial(_spec(), "never", None, sink, session_provider=lambda spec: reach_session)
    worker = threading.Thread(target=trial.run, daemon=True)
    worker.start()
    assert asked.wait(60), "the trial never asked for help"
    assert trial.assistance_pending is not None and worker.is_alive()  # it waits for the person
    trial.stop()
    worker.join(30)
    assert not worker.is_alive(), "a stopped trial still waits for an answer"
    answers = [r.event["data"] for r in records if getattr(r, "event", {}).get("type") == "assistance" and "answer" in r.event["data"]]
    assert answers and answers[0]["answer"] == "cannot" and answers[0]["note"] == STOPPED_NOTE
    ended = [r for r in records if isinstance(r, TrialEnded)]
    assert ended and ended[0].error is None and ended[0].result["success"] is False


def test_the_console_assistant_answers_once_and_cancel_frees_it():
    seen = []
    assistant = ConsoleAssistant(lambda request, context: seen.append((request, context)))
    assert assistant.resolve(True) is False  # nothing waits: nothing changes
    box = []
    waiter = threading.Thread(target=lambda: box.append(assistant.answer({"request": "replace_bottle", "target": "station_acid", "reason": "empty bottle"})))
    waiter.start()
    while not seen:
        threading.Event().wait(0.01)
    assert assistant.resolve(False, "  no spare  ") is True and assistant.resolve(True) is False  # the first answer counts
    waiter.join(5)
    assert box[0].done is False and box[0].by == PERSON and box[0].note == "no spare"
    assistant.cancel()
    after = assistant.answer({"request": "replace_bottle", "target": "station_acid", "reason": "empty bottle"})
    assert after.done is False and after.note == STOPPED_NOTE and len(seen) == 1  # never shown once stopped


async def test_quitting_while_a_request_waits_answers_it_and_the_trial_ends(reach_session):
    posted = Posted()
    app = LabConsoleApp(_spec(), approval="risky", session=reach_session, cursor_blink=False)
    async with app.run_test(size=SIZE, message_hook=posted) as pilot:
        await _the_request(pilot, app, posted)
        live = app.run_screen.live
        await pilot.press("q")  # quit while the dialog waits (the app closes either way as the block ends)
    import time

    deadline = time.monotonic() + 30
    while not live.finished and time.monotonic() < deadline:
        time.sleep(0.05)
    assert live.finished, "the trial still waits for an answer after the console quit"
    assert live.assistant.pending is None
