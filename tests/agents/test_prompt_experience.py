"""What the LLM Operator's prompt quotes of retrieved experience."""

from __future__ import annotations

from agents.policies.prompt import MAX_EXPERIENCE, MAX_SAFETY, experience_block, prompt_experience


def _record(i: int, kind: str) -> dict:
    return {"id": f"{kind}-{i}", "kind": kind, "record_score": 1.0, "condition": {"lab_id": "lab-1", "task": "ph"},
            "text": f"{kind} record {i}: before dispense check dose_limit" if kind == "safety" else f"{kind} record {i}"}


def test_safety_records_keep_their_place_in_the_prompt_behind_higher_ranked_skills() -> None:
    ranked = [_record(i, "skill") for i in range(4)] + [_record(i, "strategy") for i in range(2)] + [_record(i, "safety") for i in range(4)]
    chosen = prompt_experience(ranked)
    assert [e["id"] for e in chosen if e["kind"] == "safety"] == [f"safety-{i}" for i in range(MAX_SAFETY)]
    assert len([e for e in chosen if e["kind"] != "safety"]) == MAX_EXPERIENCE
    block = experience_block(chosen)
    # Quoted by rank, not by bank id (ids are random: a replayed prompt must be the recorded one).
    assert '"id": "E4"' in block and "safety-0" not in block and "safety record 0: before dispense check dose_limit" in block


def test_without_safety_records_the_prompt_quotes_the_top_records_only() -> None:
    ranked = [_record(i, "skill") for i in range(5)]
    assert [e["id"] for e in prompt_experience(ranked)] == [f"skill-{i}" for i in range(MAX_EXPERIENCE)]
