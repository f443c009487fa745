"""A household episode is recorded to MCAP through the recorder labconsole uses for trials."""

from __future__ import annotations

from labconsole.experiments.alfworld import StreamConfig, run_stream
from recordings import read_events


def test_an_episode_recording_holds_its_whole_event_stream(scripted_room, tmp_path):
    run = run_stream(StreamConfig(method="react", tasks=1, record=str(tmp_path)), world=scripted_room, games=["g-scripted"])
    assert run.rows[0].won
    (path,) = tmp_path.glob("*.mcap")
    events = list(read_events(path))
    types = [e["type"] if isinstance(e, dict) else e.type for e in events]
    assert types[0] == "trial.start" and types[-1] == "trial.end"
    assert {"state", "proposal", "gate", "decision", "dispatch"} <= set(types)
    seqs = [e["seq"] if isinstance(e, dict) else e.seq for e in events]
    assert seqs == list(range(len(seqs)))
