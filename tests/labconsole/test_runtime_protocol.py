"""The runtime protocol: every record survives the wire unchanged, anything else is refused,
and the console turns each record a trial shows into its Textual message."""

from __future__ import annotations

import dataclasses
import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labconsole.runtime import protocol as p

# JSON values, as the event stream carries them (docs/contracts.md). NaN is left out only
# because it never equals itself; infinities and the odd unicode key are in.
_scalars = st.none() | st.booleans() | st.integers(-(2**53), 2**53) | st.floats(allow_nan=False) | st.text(max_size=12)
json_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=20)
json_objects = st.dictionaries(st.text(max_size=8), json_values, max_size=5)
finite = st.floats(allow_nan=False, allow_infinity=False)
opt_text = st.none() | st.text(max_size=20)
points = st.dictionaries(st.sampled_from(["ph", "ec_us_cm", "balance_g"]), st.lists(st.tuples(finite, finite), max_size=6), max_size=3)


@st.composite
def thumbnails(draw: st.DrawFn) -> p.CameraThumbnail:
    w, h = draw(st.integers(0, 6)), draw(st.integers(0, 4))
    rgb = draw(st.none() | st.binary(min_size=w * h * 3, max_size=w * h * 3))
    return p.CameraThumbnail(draw(finite), draw(st.integers(0, 10**6)), w, h, rgb)


predictions = st.builds(p.Prediction, action=json_objects, ok=st.booleans(), fault=opt_text, message=st.text(max_size=20), lab_time_s=finite,
                        before=json_objects, after=json_objects, feedback=json_objects, wall_s=finite, error=opt_text)
speeds = st.none() | st.floats(min_value=0.001, max_value=1e4)

#: A strategy for every record of the protocol; a record without one fails the test below.
STRATEGIES: dict[type, st.SearchStrategy] = {
    p.TrialEvent: st.builds(p.TrialEvent, json_objects),
    p.SeriesUpdate: st.builds(p.SeriesUpdate, points, finite),
    p.CameraThumbnail: thumbnails(),
    p.ApprovalRequest: st.builds(p.ApprovalRequest, json_objects, json_objects),
    p.AssistanceRequest: st.builds(p.AssistanceRequest, json_objects, json_objects),
    p.PreviewResult: st.builds(p.PreviewResult, st.text(max_size=16), predictions),
    p.TrialEnded: st.builds(p.TrialEnded, st.none() | json_objects, opt_text),
    p.TrialClosed: st.builds(p.TrialClosed),
    p.BankReply: st.builds(p.BankReply, st.integers(0, 10**9), json_values, opt_text),
    p.StartTrial: st.builds(p.StartTrial, json_objects, st.sampled_from(["always", "risky", "never"]), st.lists(json_objects, max_size=3), speeds),
    p.Decide: st.builds(p.Decide, st.sampled_from(["approve", "veto", "edit"]), st.none() | json_objects, st.text(max_size=20)),
    p.AnswerAssistance: st.builds(p.AnswerAssistance, st.booleans(), st.text(max_size=20)),
    p.RequestPreview: st.builds(p.RequestPreview, json_objects, opt_text, st.text(max_size=16)),
    p.Pause: st.builds(p.Pause),
    p.Resume: st.builds(p.Resume),
    p.Stop: st.builds(p.Stop),
    p.SetMode: st.builds(p.SetMode, st.sampled_from(["always", "risky", "never"])),
    p.SetRules: st.builds(p.SetRules, st.lists(json_objects, max_size=3)),
    p.SetSpeed: st.builds(p.SetSpeed, speeds),
    p.BankCall: st.builds(p.BankCall, st.integers(0, 10**9), st.sampled_from(["sql", "get", "history"]), st.lists(json_values, max_size=3)),
    p.Close: st.builds(p.Close),
}


def test_every_record_of_the_protocol_has_a_strategy_here():
    assert set(STRATEGIES) == set(p.RECORDS.values())


@settings(max_examples=300, deadline=None)
@given(st.one_of(*STRATEGIES.values()))
def test_every_record_round_trips_through_pack_and_unpack(record):
    frame = p.pack(record)
    assert isinstance(frame, bytes)
    back = p.unpack(frame)
    assert type(back) is type(record) and back == record


def test_a_frame_is_plain_json_naming_its_record():
    frame = p.pack(p.CameraThumbnail(1.5, 7, 1, 1, b"\x01\x02\x03"))
    assert json.loads(frame) == {"record": "CameraThumbnail", "fields": {"t_lab": 1.5, "seq": 7, "width": 1, "height": 1, "rgb": "AQID"}}


def test_a_recorded_event_crosses_unchanged(scripted_events):
    for event in scripted_events:
        assert p.unpack(p.pack(p.TrialEvent(event))).event == event


@pytest.mark.parametrize(("frame", "why"), [
    (b"\xff not json", "not JSON"),
    (b"[1, 2]", '"record"'),
    (b'{"record": "Stop"}', '"fields"'),
    (b'{"record": "Teleport", "fields": {}}', "unknown record 'Teleport'"),
    (b'{"record": "SetMode", "fields": {}}', "lacks field"),
    (b'{"record": "Stop", "fields": {"now": true}}', "has no field"),
    (b'{"record": "CameraThumbnail", "fields": {"t_lab": 0, "seq": 0, "width": 1, "height": 1, "rgb": "***"}}', "does not decode"),
])
def test_anything_but_a_record_is_refused_with_what_was_wrong(frame, why):
    with pytest.raises(p.ProtocolError, match=why):
        p.unpack(frame)


def test_only_records_of_the_protocol_are_packed():
    @dataclasses.dataclass(frozen=True)
    class Stop:  # same name, not the protocol's record
        pass

    with pytest.raises(p.ProtocolError, match="not a record"):
        p.pack(Stop())
    with pytest.raises(p.ProtocolError, match="not a record"):
        p.pack({"record": "Stop", "fields": {}})


def test_odd_values_in_a_free_payload_arrive_as_what_a_person_would_read():
    import datetime

    import numpy as np

    reply = p.unpack(p.pack(p.BankReply(1, [["created_at", "n"], [[datetime.datetime(2026, 1, 2, 3, 4, 5), np.int64(3), np.float32(0.5)]]])))
    assert reply.value == [["created_at", "n"], [["2026-01-02 03:04:05", 3, 0.5]]]


def test_the_console_turns_each_shown_record_into_its_message(scripted_events):
    from labconsole.app.messages import ApprovalRequested, AssistanceRequested, CameraFrame, LabEvent, PreviewReady, SensorsUpdated, TrialFinished, message_for

    camera = next(e for e in scripted_events if e["type"] == "camera")
    from labconsole.runtime.thumbnail import thumbnail_record

    thumb = p.unpack(p.pack(thumbnail_record(camera)))
    frame = message_for(thumb)
    assert isinstance(frame, CameraFrame) and frame.rgb.shape == (thumb.height, thumb.width, 3) and frame.seq == camera["seq"]
    prediction = p.Prediction({"action": "wait", "args": {}}, True, None, "ok", 2.0, {}, {})
    shown = [message_for(r) for r in (p.TrialEvent(scripted_events[3]), p.SeriesUpdate({"ph": [(1.0, 7.3)]}, 1.0), p.ApprovalRequest({"action": "wait"}, {"step": 2}),
                                       p.PreviewResult("h", prediction), p.TrialEnded({"success": True}),
                                       p.AssistanceRequest({"request": "move_into_reach", "target": "station_acid", "reason": "[b]x[/b]"}, {"step": 11}))]
    assert [type(m) for m in shown] == [LabEvent, SensorsUpdated, ApprovalRequested, PreviewReady, TrialFinished, AssistanceRequested]
    assert shown[5].request["reason"] == "[b]x[/b]" and shown[5].context == {"step": 11}
    assert shown[0].event == scripted_events[3] and shown[1].snapshot.latest("ph") == 7.3 and shown[3].prediction is prediction
    for internal in (p.TrialClosed(), p.BankReply(1, None), p.Stop()):
        with pytest.raises(TypeError):
            message_for(internal)
