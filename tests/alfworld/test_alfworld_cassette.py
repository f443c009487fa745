"""ALFWorld streams through a cassette: a real local model's stream recorded, replayed with no
endpoint into the same results, and a tampered cassette refused with the difference named.

The live recording talks to the project's local model server (SmolLM2-135M, the ``server_url``
fixture) for one game of two commands; the rest replays from its file or uses a scripted
endpoint (eval), so only that one recording costs model time. The commands run in this process
(``labconsole.cli.main``), as a person runs them, stdout captured.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from labconsole.cli import main
from tests.loopback_endpoint import LoopbackEndpoint

#: Nothing listens here: a replay that tried to reach an endpoint would fail.
DEAD_URL = "http://127.0.0.1:9/v1"
STREAM = ["alfworld", "stream", "--tasks", "1", "--split", "valid_unseen", "--seed", "1", "--max-steps", "2", "--policy", "llm",
          "--llm-model", "smollm2", "--llm-mode", "json", "--llm-timeout", "600", "--json", "--quiet"]


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, Any, str]:
    """(exit status, the JSON on stdout or None, stderr) of one command."""
    rc = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    return rc, (json.loads(out) if out.strip().startswith("{") else None), err


def stable(doc: Any) -> Any:
    """A stream's results without its wall clocks and the endpoint's address."""
    if isinstance(doc, dict):
        return {k: stable(v) for k, v in doc.items()
                if k not in ("wall_s", "base_url") and not k.startswith(("agent_step_", "episode_overhead_"))}
    if isinstance(doc, list):
        return [stable(v) for v in doc]
    return doc


@pytest.fixture(scope="module")
def recorded(server_url, games_root, tmp_path_factory) -> tuple[Path, dict[str, Any]]:
    """One game of a real model's stream, recorded: (the cassette, the stream's JSON)."""
    cassette = tmp_path_factory.mktemp("alf-cassette") / "stream.cassette.json"
    out = cassette.with_name("live.json")  # a module fixture has no capsys: the JSON through --out
    rc = main([*STREAM, "--llm-base-url", server_url, "--llm-record", str(cassette), "--out", str(out)])
    assert rc == 0 and cassette.exists()
    return cassette, json.loads(out.read_text())


@pytest.mark.timeout(900)  # a 135M model on a shared 2-core box: about 10 s a request
def test_a_real_models_stream_replays_with_no_endpoint_into_the_same_results(recorded, capsys):
    cassette, live = recorded
    doc = json.loads(cassette.read_text())
    track = doc["tracks"]["stream"]
    costs = live["summary"]["llm"]
    assert costs["requests"] == len(track) >= 2, "every request of the stream is on the one track"
    assert costs["prompt_tokens"] > 0 and live["curve"][0]["llm"]["requests"] == len(track), "the game's costs are in its row"
    assert costs["parse_failures"] == live["summary"]["parse_retries"], "every refused reply is a parse failure"
    rc, again, err = cli(capsys, *STREAM, "--llm-base-url", DEAD_URL, "--llm-replay", str(cassette))
    assert rc == 0 and "none asked anew" in err
    assert stable(again) == stable(live), "the replay reproduces the stream, its costs included"
    assert again["summary"]["llm"]["latency_s"] == costs["latency_s"], "the recorded latencies are the replay's"


def test_a_tampered_request_stops_the_replay_and_names_the_field(recorded, tmp_path, capsys):
    cassette, _ = recorded
    doc = json.loads(cassette.read_text())
    first = doc["tracks"]["stream"][0]["request"]["messages"][1]
    first["content"] = first["content"].replace("Task:", "Task (edited):", 1)
    bad = tmp_path / "request.cassette.json"
    bad.write_text(json.dumps(doc))
    rc, out, err = cli(capsys, *STREAM, "--llm-base-url", DEAD_URL, "--llm-replay", str(bad))
    assert rc == 1 and out is None
    assert "cassette track 'stream', request 1" in err and "messages[1].content" in err and "(edited)" in err


def test_a_tampered_reply_makes_the_next_request_differ_and_stops_the_replay(recorded, tmp_path, capsys):
    cassette, live = recorded
    doc = json.loads(cassette.read_text())
    attempt = doc["tracks"]["stream"][0]["attempts"][0]
    body = json.loads(attempt["body"])
    # A valid reply the model did not give: the game then goes another way than recorded.
    body["choices"][0]["message"] = {"role": "assistant", "content": json.dumps({"thought": "check my hands", "command": "inventory"})}
    attempt["body"] = json.dumps(body)
    bad = tmp_path / "reply.cassette.json"
    bad.write_text(json.dumps(doc))
    rc, out, err = cli(capsys, *STREAM, "--llm-base-url", DEAD_URL, "--llm-replay", str(bad))
    assert rc == 1 and out is None, "never a silent new answer"
    assert "cassette track 'stream', request 2" in err and "differs from the recorded one at messages" in err


def _look(body: dict[str, Any], path: str) -> dict[str, Any]:
    """A scripted endpoint's reply: always ``look`` (for the cheap eval round trip)."""
    text = json.dumps({"thought": "see what is here", "command": "look"})
    return {"choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": text}}],
            "usage": {"prompt_tokens": 500, "completion_tokens": 15}}


def test_an_eval_records_and_replays_and_reports_its_costs(games_root, tmp_path, capsys):
    model = LoopbackEndpoint(_look)
    args = ["alfworld", "eval", "--split", "valid_unseen", "--games", "2", "--max-steps", "2", "--policy", "llm", "--llm-model", "looker",
            "--llm-mode", "json", "--json", "--quiet"]
    try:
        rc, live, err = cli(capsys, *args, "--llm-base-url", model.url, "--llm-record", str(tmp_path / "eval.json"))
    finally:
        model.close()
    assert rc == 0 and "recorded 4 model requests" in err
    assert live["summary"]["llm"]["requests"] == len(model.requests) == 4
    assert live["summary"]["llm"]["prompt_tokens"] == 2000 and live["summary"]["llm"]["parse_failures"] == 0
    assert [r["llm"]["completion_tokens"] for r in live["curve"]] == [30, 30]
    rc, again, err = cli(capsys, *args, "--llm-base-url", DEAD_URL, "--llm-replay", str(tmp_path / "eval.json"))
    assert rc == 0 and stable(again) == stable(live) and "none asked anew" in err
    # One game more than recorded: the replay runs out of answers and says so.
    more = [*args]
    more[more.index("--games") + 1] = "3"
    rc, _, err = cli(capsys, *more, "--llm-base-url", DEAD_URL, "--llm-replay", str(tmp_path / "eval.json"))
    assert rc == 1 and "has 4 recorded requests" in err


def test_cassette_flags_are_refused_before_any_game(games_root, tmp_path, capsys):
    stream = ["alfworld", "stream", "--tasks", "1", "--split", "valid_unseen", "--json", "--quiet"]
    (tmp_path / "old.json").write_text("{}")
    rc, _, err = cli(capsys, *stream, "--policy", "llm", "--llm-record", str(tmp_path / "old.json"))
    assert rc == 1 and "never replaced" in err
    rc, _, err = cli(capsys, *stream, "--llm-replay", str(tmp_path / "old.json"))
    assert rc == 2 and "--policy llm" in err
    rc, _, err = cli(capsys, *stream, "--policy", "llm", "--llm-replay", str(tmp_path / "missing.json"))
    assert rc == 1 and "cannot open the cassette" in err
    rc, _, err = cli(capsys, *stream, "--policy", "llm", "--llm-replay", str(tmp_path / "old.json"))
    assert rc == 1 and "is not a cassette" in err
    rc, _, err = cli(capsys, "alfworld", "eval", "--games", "1", "--policy", "llm", "--json", "--quiet",
                     "--llm-record", str(tmp_path / "a.json"), "--llm-replay", str(tmp_path / "old.json"))
    assert rc == 2 and "exclude each other" in err
    assert not (tmp_path / "a.json").exists()
