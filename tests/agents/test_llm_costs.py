"""What a model costs: one ``llm`` event per request on the trial's stream (and its own MCAP topic),
tokens from the endpoint's usage or counted, parse failures and refusals; a prompt kept within its
budget, cut in the documented order."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import pytest
from mcap.reader import make_reader

from agents.goals import Goal
from agents.loop.trial import TrialConfig, TrialRunner
from agents.methods import get_method
from agents.policies import prompt
from agents.policies.llm import LLMPolicy
from agents.policies.llm_client import ChatClient
from agents.policies.llm_costs import ModelCosts, count_tokens
from agents.policies.operator import OperatorContext, RetrievedExperience
from agents.state import Addition, Reading
from recordings import RecordingWriter, read_events


def _content(text: str | None, usage: dict[str, int] | None = None, refusal: str | None = None) -> dict[str, Any]:
    msg: dict[str, Any] = {"role": "assistant", "content": text}
    if refusal is not None:
        msg["refusal"] = refusal
    body: dict[str, Any] = {"choices": [{"index": 0, "finish_reason": "stop", "message": msg}]}
    if usage is not None:
        body["usage"] = usage
    return body


REPLIES = [
    _content('{"action": "wait", "action": "finish", "args": {}}'),  # a duplicate key: refused, re-asked
    _content('{"intent": "look first", "action": "observe", "args": {}}', usage={"prompt_tokens": 300, "completion_tokens": 12}),
    _content(None, refusal="I can't help with operating lab equipment."),  # the model declines
    _content('{"action": "finish", "args": {"report": "done"}}'),
]


def _scripted_trial(events: list[dict[str, Any]], replies: list[dict[str, Any]]) -> Any:
    from sim.benches.chemistry import ChemistryBench

    answers = list(replies)
    client = ChatClient("http://llm.test/v1", "tiny", "", timeout_s=5, http_retries=0,
                        transport=httpx.MockTransport(lambda request: httpx.Response(200, json=answers.pop(0))))
    policy = LLMPolicy(client=client, mode="json", max_retries=1, max_tokens=64)
    cfg = TrialConfig(goal=Goal(task="ph", target_ph=5.0), method="inner", seed=1, max_steps=6, camera_events=False)
    return TrialRunner(ChemistryBench(), policy, cfg, subscribers=[events.append])


def test_every_request_is_one_llm_event_with_its_tokens_latency_and_outcome() -> None:
    events: list[dict[str, Any]] = []
    _scripted_trial(events, REPLIES).run()
    llm = [e["data"] for e in events if e["type"] == "llm"]
    assert len(llm) == 4
    assert [d["parse_failure"]["code"] if d["parse_failure"] else None for d in llm] == ["parse.duplicate_key", None, "parse.empty", None]
    assert [d["reask"] for d in llm] == [0, 1, 0, 1]
    assert (llm[1]["prompt_tokens"], llm[1]["completion_tokens"], llm[1]["tokens_counted"]) == (300, 12, False)
    assert all(d["tokens_counted"] and d["prompt_tokens"] > 100 for d in (llm[0], llm[2], llm[3])), "counted when the endpoint gave no usage"
    assert llm[2]["refusal"].startswith("I can't help") and not llm[0]["refusal"]
    assert llm[0]["request"]["messages"][1]["role"] == "user" and llm[0]["prompt"]["budget"] == 4096 - 64
    assert all(d["latency_s"] >= 0 and d["model"] == "tiny" and d["purpose"] == "operator" for d in llm)
    first_proposal = next(i for i, e in enumerate(events) if e["type"] == "proposal")
    assert [e["type"] for e in events[:first_proposal]].count("llm") == 2, "a step's requests come before its proposal"


def test_the_trial_costs_sum_its_llm_events() -> None:
    events: list[dict[str, Any]] = []
    runner = _scripted_trial(events, REPLIES)
    costs = ModelCosts()
    runner.stream.subscribe(costs)
    runner.run()
    c = costs.to_dict()
    assert (c["requests"], c["parse_failures"], c["refusals"], c["counted_requests"], c["errors"]) == (4, 2, 1, 3, 0)
    llm = [e["data"] for e in events if e["type"] == "llm"]
    assert c["prompt_tokens"] == sum(d["prompt_tokens"] for d in llm) and c["tokens"] == c["prompt_tokens"] + c["completion_tokens"]
    assert c["max_prompt_tokens"] == max(d["prompt_tokens"] for d in llm)


def test_an_endpoint_that_fails_is_costed_as_an_error_with_its_retries() -> None:
    from sim.benches.chemistry import ChemistryBench

    client = ChatClient("http://llm.test/v1", "tiny", "", timeout_s=5, http_retries=1,
                        transport=httpx.MockTransport(lambda request: httpx.Response(503, text="overloaded")))
    events: list[dict[str, Any]] = []
    cfg = TrialConfig(goal=Goal(task="ph", target_ph=5.0), method="inner", seed=1, max_steps=3, camera_events=False)
    TrialRunner(ChemistryBench(), LLMPolicy(client=client, mode="json", max_retries=0), cfg, subscribers=[events.append]).run()
    (first, *_) = [e["data"] for e in events if e["type"] == "llm"]
    assert first["error"]["code"] == "llm.http" and first["http_retries"] == 1 and first["reply"] is None


def test_llm_events_are_recorded_on_their_own_topic_with_their_schema(tmp_path: Path) -> None:
    events: list[dict[str, Any]] = []
    runner = _scripted_trial(events, REPLIES)
    writer = RecordingWriter(tmp_path / "trial.mcap")
    runner.stream.subscribe(writer.write)
    runner.run()
    writer.close()
    with open(tmp_path / "trial.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics["/events/llm"] == "labevolver.event.llm"
    schema = next(s for s in summary.schemas.values() if s.name == "labevolver.event.llm")
    assert "prompt_tokens" in json.loads(schema.data)["properties"]["data"]["properties"]
    recorded = [e["data"] for e in read_events(tmp_path / "trial.mcap", types=["llm"])]
    assert recorded == [e["data"] for e in events if e["type"] == "llm"]


# --------------------------------------------------------------------------- the prompt's budget


def _crowded_context(state: Any, inventory: dict[str, Any]) -> OperatorContext:
    """A late step: 30 steps of history, 8 experience records of 300 characters, many readings."""
    for i in range(12):
        state.additions.append(Addition("HCl", 0.5 + i / 10, requested_g=0.6))
        state.readings.append(Reading(ph=7.0 - i / 5, ec_us_cm=220.0 + i, after_additions=i + 1))
    history = [{"step": s, "action": {"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}, "ok": True, "feedback": {"ph": 6.1, "ec_us_cm": 230.0}} for s in range(1, 31)]
    experience = [RetrievedExperience(id=f"2026-{i:04d}", kind="safety" if i % 2 else "skill", text=("before pour check dose_limit " * 12)[:300], payload={},
                                      condition={"lab_id": "lab-1", "task": "ph"}, retrieval_score=0.9, record_score=1.0) for i in range(8)]
    exc = {"layer": "physical", "code": "phys.overflow", "message": "the beaker would overflow", "remedy": "pour at most 20 g"}
    return OperatorContext(goal=Goal(task="ph", target_ph=5.0), state=state, inventory=inventory, skills=[], experience=experience,
                           checkpoint={"step": 2, "summary": "did things; " * 60}, last_exception=exc, history=history, step=31)


def test_counted_tokens_are_no_fewer_than_words_and_marks_nor_a_third_of_the_characters() -> None:
    assert count_tokens("pH 7.31 after 3.5 g HCl") == 10  # pH 7 . 31 after 3 . 5 g HCl
    assert count_tokens("x" * 300) == 100 and count_tokens("") == 0


def test_a_crowded_prompt_is_cut_in_order_until_it_fits(state, inventory) -> None:
    ctx = _crowded_context(state, inventory)
    names = [c[0] for c in prompt.CUTS]
    full, size_full = prompt.step_messages(ctx, ["observe", "finish", "pour"], True, 100_000)
    assert size_full.cut == () and not size_full.over_budget
    budget = size_full.tokens * 2 // 3
    messages, size = prompt.step_messages(ctx, ["observe", "finish", "pour"], True, budget)
    assert size.tokens <= budget and not size.over_budget
    assert size.cut and list(size.cut) == names[: len(size.cut)], "cuts are taken in the documented order"
    assert size.cut[0] == "older steps"
    text = messages[1]["content"]
    assert "phys.overflow" in text and "pour at most 20 g" in text, "the last refusal and its remedy are never cut"


def test_a_prompt_that_cannot_fit_says_so_and_keeps_what_is_never_cut(state, inventory) -> None:
    ctx = _crowded_context(state, inventory)
    messages, size = prompt.step_messages(ctx, ["observe", "finish"], True, 50)
    assert size.over_budget and list(size.cut) == [c[0] for c in prompt.CUTS]
    assert "Experience from earlier trials" not in messages[1]["content"]
    assert "pH 5.0" in messages[0]["content"] and "pour at most 20 g" in messages[1]["content"]


def test_experience_is_quoted_by_rank_and_the_proposal_cites_the_real_ids(state, inventory) -> None:
    ctx = _crowded_context(state, inventory)
    ctx.last_exception = None
    sent: list[dict[str, Any]] = []

    def answer(request: httpx.Request) -> httpx.Response:
        sent.append(json.loads(request.content))
        return httpx.Response(200, json=_content('{"action": "observe", "args": {}}'))

    policy = LLMPolicy(client=ChatClient("http://llm.test/v1", "m", "", transport=httpx.MockTransport(answer)), mode="json")
    policy.reset(ctx.goal, get_method("labevolver"))
    proposal = policy.propose(ctx)
    user = sent[0]["messages"][1]["content"]
    assert '"id": "E1"' in user and "2026-0000" not in user
    assert proposal.used_experience == ["2026-0000", "2026-0002", "2026-0004", "2026-0001", "2026-0003", "2026-0005"]


@pytest.mark.parametrize("context", [300, 200])
def test_a_context_too_small_for_the_reply_is_refused(context: int) -> None:
    with pytest.raises(ValueError, match="no room for a prompt"):
        LLMPolicy(base_url="http://llm.test/v1", model="m", max_tokens=200, context_tokens=context)
