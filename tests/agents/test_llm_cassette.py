"""Cassettes: a model's requests and replies recorded once and replayed exactly, offline.

The endpoint here is scripted (httpx mock transport); ``test_llm_server.py`` records and replays
a real local model's trial.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import pytest

from agents.policies.cassette import Cassette, CassetteError, CassetteMismatch, first_difference
from agents.policies.llm_client import ChatClient, LLMError

MESSAGES = [{"role": "system", "content": "You operate a lab robot."}, {"role": "user", "content": "State: pH 7.31. Choose the next action."}]


def _reply(text: str, usage: dict[str, int] | None = None) -> dict[str, Any]:
    body: dict[str, Any] = {"choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": text}}]}
    if usage is not None:
        body["usage"] = usage
    return body


class Endpoint:
    """A scripted endpoint: answers from a list (a dict, an httpx.Response or an exception)."""

    def __init__(self, *answers: Any):
        self.answers, self.calls = list(answers), 0

    def __call__(self, request: httpx.Request) -> httpx.Response:
        self.calls += 1
        a = self.answers.pop(0)
        if isinstance(a, Exception):
            raise a
        return a if isinstance(a, httpx.Response) else httpx.Response(200, json=a)


def _recording(tmp_path: Path, endpoint: Endpoint, **kw: Any) -> tuple[Path, list[Any]]:
    """Record the requests ``kw`` asks for (a list of chat() keyword sets) into a cassette."""
    path = tmp_path / "run.cassette.json"
    cassette = Cassette.record(path)
    client = ChatClient("http://llm.test/v1", "m", "sk-secret", timeout_s=5, http_retries=1, transport=httpx.MockTransport(endpoint), cassette=cassette.track("trial"))
    out = []
    for call in kw["calls"]:
        try:
            out.append(client.chat(MESSAGES, **call))
        except LLMError as exc:
            out.append(exc)
    cassette.save()
    return path, out


def _replayer(path: Path, track: str = "trial") -> tuple[Cassette, ChatClient]:
    cassette = Cassette.replay(path)
    # No transport, no endpoint: a replaying client opens no connection at all.
    return cassette, ChatClient("http://127.0.0.1:9/v1", "m", "", timeout_s=5, http_retries=1, cassette=cassette.track(track))


def test_a_recorded_exchange_replays_the_same_replies_without_any_endpoint(tmp_path: Path) -> None:
    endpoint = Endpoint(_reply('{"action": "observe", "args": {}}', {"prompt_tokens": 41, "completion_tokens": 9}), _reply('{"action": "finish", "args": {"report": "done"}}'))
    path, live = _recording(tmp_path, endpoint, calls=[{"max_tokens": 64}, {"max_tokens": 64, "temperature": 0.0, "seed": 3}])
    cassette, client = _replayer(path)
    again = [client.chat(MESSAGES, max_tokens=64), client.chat(MESSAGES, max_tokens=64, temperature=0.0, seed=3)]
    assert [r.content for r in again] == [r.content for r in live]
    assert [(r.usage, r.elapsed_s, r.http_retries) for r in again] == [(r.usage, r.elapsed_s, r.http_retries) for r in live], "the costs replay as recorded"
    assert live[0].usage.counted is False and live[1].usage.counted is True, "the endpoint's usage when it gave one, else counted"
    cassette.check_played()
    assert endpoint.calls == 2 and client._http is None


def test_a_replayed_request_that_differs_stops_naming_the_first_difference(tmp_path: Path) -> None:
    path, _ = _recording(tmp_path, Endpoint(_reply("{}")), calls=[{"max_tokens": 64}])
    _, client = _replayer(path)
    changed = [MESSAGES[0], {"role": "user", "content": "State: pH 7.32. Choose the next action."}]
    with pytest.raises(CassetteMismatch) as err:
        client.chat(changed, max_tokens=64)
    assert err.value.where == "messages[1].content" and err.value.index == 0
    assert "character 13" in str(err.value) and "7.31" in str(err.value) and "7.32" in str(err.value)


@pytest.mark.parametrize("change, where", [({"temperature": 0.7}, "temperature"), ({"max_tokens": 65}, "max_tokens"),
                                           ({"response_format": {"type": "json_object"}}, "response_format"), ({"seed": None}, "seed")])
def test_a_different_sampling_setting_is_a_different_request(tmp_path: Path, change: dict[str, Any], where: str) -> None:
    path, _ = _recording(tmp_path, Endpoint(_reply("{}")), calls=[{"max_tokens": 64}])
    _, client = _replayer(path)
    with pytest.raises(CassetteMismatch) as err:
        client.chat(MESSAGES, **{"max_tokens": 64, **change})
    assert err.value.where == where


def test_a_replay_that_asks_more_than_was_recorded_stops_instead_of_asking_the_model(tmp_path: Path) -> None:
    path, _ = _recording(tmp_path, Endpoint(_reply("{}")), calls=[{"max_tokens": 64}])
    _, client = _replayer(path)
    client.chat(MESSAGES, max_tokens=64)
    with pytest.raises(CassetteMismatch, match="has 1 recorded requests and the replayed run sent request 2"):
        client.chat(MESSAGES, max_tokens=64)


def test_a_replay_that_stops_short_is_reported(tmp_path: Path) -> None:
    path, _ = _recording(tmp_path, Endpoint(_reply("{}"), _reply("{}")), calls=[{}, {}])
    cassette, client = _replayer(path)
    client.chat(MESSAGES)
    with pytest.raises(CassetteMismatch, match="asked 1 of 2 recorded requests"):
        cassette.check_played()


def test_timeouts_and_retries_replay_as_they_happened(tmp_path: Path) -> None:
    endpoint = Endpoint(httpx.ConnectTimeout("slow"), _reply("late but here"), httpx.ConnectError("refused"), httpx.ConnectError("refused"))
    path, live = _recording(tmp_path, endpoint, calls=[{}, {}])
    assert live[0].content == "late but here" and live[0].http_retries == 1
    assert isinstance(live[1], LLMError) and live[1].code == "llm.transport" and live[1].http_retries == 1
    _, client = _replayer(path)
    first = client.chat(MESSAGES)
    with pytest.raises(LLMError) as err:
        client.chat(MESSAGES)
    assert (first.content, first.http_retries, first.elapsed_s) == (live[0].content, 1, live[0].elapsed_s)
    assert (err.value.code, str(err.value)) == (live[1].code, str(live[1]))


def test_the_key_is_never_written_to_a_cassette(tmp_path: Path) -> None:
    path, _ = _recording(tmp_path, Endpoint(_reply("{}")), calls=[{}])
    assert "sk-secret" not in path.read_text()


def test_an_existing_cassette_is_never_replaced(tmp_path: Path) -> None:
    path, _ = _recording(tmp_path, Endpoint(_reply("{}")), calls=[{}])
    with pytest.raises(CassetteError, match="never replaced"):
        Cassette.record(path)


@pytest.mark.parametrize("text, needle", [
    ("not json", "not a readable JSON cassette"),
    ('{"format": "something else"}', "is not a cassette"),
    ('{"format": "labevolver.llm-cassette", "version": 99, "tracks": {}}', "version 99"),
    ('{"format": "labevolver.llm-cassette", "version": 1, "tracks": {"trial": [{"request": {}, "attempts": [{"status": "200", "body": 1}]}]}}', "integer 'status'"),
])
def test_a_file_that_is_no_cassette_is_refused_with_what_is_wrong(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(CassetteError, match=needle):
        Cassette.replay(path)


def test_a_track_the_cassette_lacks_is_named_with_the_ones_it_has(tmp_path: Path) -> None:
    path, _ = _recording(tmp_path, Endpoint(_reply("{}")), calls=[{}])
    with pytest.raises(CassetteError, match="no track 'ph-react' .*it has: trial"):
        Cassette.replay(path).track("ph-react")


def test_a_replayed_reply_is_parsed_as_strictly_as_a_live_one(tmp_path: Path) -> None:
    """A shared cassette is untrusted: a 40-deep reply body is refused unparsed, as from the network."""
    path = tmp_path / "hostile.json"
    body = "[" * 40 + "]" * 40
    path.write_text(json.dumps({"format": "labevolver.llm-cassette", "version": 1, "tracks": {"trial": [
        {"request": {"model": "m", "messages": MESSAGES, "max_tokens": 256, "temperature": 0.0, "seed": 0}, "attempts": [{"status": 200, "body": body, "latency_s": 0.1}]}]}}))
    _, client = _replayer(path)
    with pytest.raises(LLMError, match="nested more than"):
        client.chat(MESSAGES)


def test_the_first_difference_walks_objects_lists_and_strings() -> None:
    assert first_difference({"a": [1, {"b": "xyz"}]}, {"a": [1, {"b": "xyz"}]}) is None
    assert first_difference({"a": [1, {"b": "xyz"}]}, {"a": [1, {"b": "xYz"}]})[0] == "a[1].b"
    assert first_difference({"a": [1, 2]}, {"a": [1]}) == ("a", "recorded 2 items, sent 1")
    assert first_difference({"a": 1}, {"a": 1, "tools": []})[0] == "tools"
