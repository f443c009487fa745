"""The Foxglove layout shipped in docs/foxglove/ opens a recording as it is: every topic a panel
names is in a real trial's recording, with the schema the panel needs, and every message path
a plot reads is a field of that topic's messages."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader

from recordings import RecordingWriter, recording_info

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "labconsole-trial.json"
#: Panel config keys that name a topic (or a message path on one).
TOPIC_KEYS = ("topicToRender", "topicPath")


def _topics_and_paths(layout: dict) -> tuple[set[str], set[str]]:
    topics, paths = set(), set()
    for panel_id, cfg in layout["configById"].items():
        for key in TOPIC_KEYS:
            if key in cfg:
                topics.add(cfg[key].split(".")[0])
        if "imageMode" in cfg:
            topics.add(cfg["imageMode"]["imageTopic"])
        for p in [*cfg.get("paths", []), *([cfg["xAxisPath"]] if "xAxisPath" in cfg else [])]:
            paths.add(p["value"])
            topics.add(p["value"].split(".")[0])
    return topics, paths


def test_every_panel_of_the_layout_finds_its_topic_and_fields(scripted_events, tmp_path):
    layout = json.loads(LAYOUT.read_text())
    referenced = {v for pane in _walk(layout["layout"]) for v in [pane]}
    assert referenced == set(layout["configById"]), "every panel is placed, every placed panel configured"
    last = scripted_events[-1]
    log = {**last, "type": "log", "seq": last["seq"] + 1, "data": {"level": "info", "name": "trial.pause", "message": "paused after step 10"}}
    path = tmp_path / "trial.mcap"
    with RecordingWriter(path, metadata={"trial_id": last["trial_id"]}) as w:
        for e in [*scripted_events, log]:
            w.write(e)
    topics = recording_info(path)["topics"]
    wanted, paths = _topics_and_paths(layout)
    assert wanted <= set(topics), wanted - set(topics)
    assert topics["/camera/rgb"]["schema"] == "foxglove.CompressedImage"
    assert topics["/log/steps"]["schema"] == topics["/log"]["schema"] == "foxglove.Log"
    bodies = {}
    for topic, body in read_messages(path):
        bodies.setdefault(topic, body)
    for p in paths:
        topic, *fields = p.split(".")
        value = bodies[topic]
        for f in fields:
            assert f in value, f"{p}: no field {f!r} in {topic}"
            value = value[f]
    steps = [b["message"] for t, b in read_messages(path) if t == "/log/steps"]
    assert any(m.startswith("step 8 gate BLOCK procedural/proc.nothing_held") for m in steps), steps[:12]


def read_messages(path: Path):
    """(topic, decoded JSON body) of every message, with the mcap library's own reader."""
    with path.open("rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            yield channel.topic, json.loads(message.data)


def _walk(node):
    if isinstance(node, str):
        yield node
        return
    yield from _walk(node["first"])
    yield from _walk(node["second"])
