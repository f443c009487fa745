"""The three trial backends offer the one TrialHandle surface, and the launcher picks the one
the console was started with (the screen never chooses)."""

from __future__ import annotations

import inspect

import pytest
from console_testkit import ph_spec

from labconsole.runtime import protocol as p
from labconsole.runtime.handle import TrialHandle, trial_state
from labconsole.runtime.launcher import TrialLauncher
from labconsole.runtime.lab_client import LabProcessTrial
from labconsole.runtime.live import LiveTrial
from labconsole.runtime.scripted import ScriptedTrial

#: What the console may use of a trial: the Protocol's members.
SURFACE = sorted({n for n in vars(TrialHandle) if not n.startswith("_")} | set(TrialHandle.__annotations__))


def _handles(script, session):
    records: list = []
    scripted = TrialLauncher(script=script).open(ph_spec(), "risky", None, records.append)
    live = TrialLauncher(session=session).open(ph_spec(), "risky", None, records.append)
    launcher = TrialLauncher()
    try:
        remote = launcher.open(ph_spec(), "risky", None, records.append)
        yield from ((scripted, ScriptedTrial), (live, LiveTrial), (remote, LabProcessTrial))
    finally:
        launcher.shutdown(None)


def test_the_launcher_picks_the_backend_and_each_offers_the_whole_surface(scripted_events, lab_session):
    for handle, cls in _handles(scripted_events, lab_session):
        assert type(handle) is cls
        missing = [name for name in SURFACE if not hasattr(handle, name)]
        assert not missing, f"{cls.__name__} lacks {missing}"
        for name in ("resolve", "preview", "set_mode", "set_rules"):
            assert list(inspect.signature(getattr(handle, name)).parameters) == list(inspect.signature(getattr(TrialHandle, name)).parameters)[1:], (cls.__name__, name)


def test_a_script_feeds_the_same_records_a_live_trial_makes(scripted_events):
    records: list = []
    launcher = TrialLauncher(script=scripted_events, script_pending=({"action": "wait", "args": {}}, {"step": 3}))
    assert launcher.inline and not launcher.lab_process
    handle = launcher.open(ph_spec(), "risky", None, records.append)
    handle.run()
    kinds = {type(r) for r in records}
    assert kinds == {p.TrialEvent, p.SeriesUpdate, p.CameraThumbnail, p.ApprovalRequest}
    assert not any(r.event["type"] in ("sensor", "camera") for r in records if isinstance(r, p.TrialEvent))
    assert records[-1] == p.ApprovalRequest({"action": "wait", "args": {}}, {"step": 3})
    assert not handle.can_preview and trial_state(handle, waiting=True) == "WAITING FOR YOU"


def test_a_bad_approval_mode_is_refused_by_every_backend(scripted_events, lab_session):
    for launcher in (TrialLauncher(script=scripted_events), TrialLauncher(session=lab_session)):
        with pytest.raises(ValueError):
            launcher.open(ph_spec(), "sometimes", None, print)
