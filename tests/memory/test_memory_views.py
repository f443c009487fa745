"""The documented SQL views, on a small scripted history."""

from __future__ import annotations

import pytest

from memory import ExperienceBank
from memory.schema import VIEWS

from memory_testkit import ph_skill

GOAL = "bring the beaker to pH 5.0 ± 0.2"


@pytest.fixture
def history(bank: ExperienceBank) -> tuple[ExperienceBank, str]:
    """Two trials: t1 learns a skill after one gate block; t2 retrieves and uses it, succeeds."""
    bank.record_trial("t1", "ph", "labevolver", "scripted", 1, "lab-1", {"target_ph": 5.0}, recording="t1.mcap")
    bank.record_step("t1", 0, {"type": "measure"}, {"ok": True}, {"ok": True})
    bank.record_step("t1", 1, {"type": "pour", "grams": 90}, {"ok": False, "layer": "physical", "code": "overflow"}, {})
    bank.record_step("t1", 2, {"type": "pour", "grams": 8}, {"ok": True}, {"ok": True})
    exp = ph_skill(trial_id="t1", step_first=1, step_last=2)
    bank.maintain([exp], [], True, "t1")
    bank.finish_trial("t1", True, {"lab_s": 300.0})
    bank.record_trial("t2", "ph", "labevolver", "scripted", 2, "lab-1", {"target_ph": 5.0})
    bank.record_step("t2", 0, {"type": "pour", "grams": 90}, {"blocked": True, "exception": {"layer": "physical", "code": "overflow"}}, {})
    hits = bank.retrieve("ph", GOAL, {"initial_ph": 6.8}, trial_id="t2", step=0)
    bank.maintain([], [h.experience.id for h in hits], True, "t2")
    bank.finish_trial("t2", True, {"lab_s": 200.0})
    return bank, exp.id


def test_every_documented_view_exists(bank: ExperienceBank) -> None:
    _, rows = bank.sql("SELECT DISTINCT view_name FROM duckdb_views() WHERE NOT internal ORDER BY view_name")  # the file's and the reader's own copies
    assert sorted(VIEWS) == [r[0] for r in rows]


def test_experience_usefulness_counts_retrievals_and_uses(history) -> None:
    bank, exp_id = history
    _, rows = bank.sql("SELECT id, times_retrieved, uses, successes, success_rate FROM experience_usefulness")
    assert rows == [(exp_id, 1, 1, 1, 1.0)]


def test_memory_growth_has_one_row_per_trial(history) -> None:
    bank, _ = history
    _, rows = bank.sql("SELECT tick, trial_id, adds, upvotes, decays, bank_size FROM memory_growth")
    assert rows == [(1, "t1", 1, 0, 0, 1), (2, "t2", 0, 1, 0, 1)]


def test_gate_intercepts_group_blocked_steps_by_rule_and_trial(history) -> None:
    bank, _ = history
    _, rows = bank.sql("SELECT rule, trial_id, tick, intercepts, first_step FROM gate_intercepts")
    assert rows == [("physical.overflow", "t1", 1, 1, 1), ("physical.overflow", "t2", 2, 1, 0)]


def test_retrieval_hit_rate_counts_records_reinforced_by_the_trial(history) -> None:
    bank, _ = history
    _, rows = bank.sql("SELECT trial_id, retrievals, distinct_retrieved, reinforced, hit_rate, success FROM retrieval_hit_rates")
    assert rows == [("t2", 1, 1, 1, 1.0, True)]


def test_provenance_points_at_the_recording_stretch(history) -> None:
    bank, exp_id = history
    _, rows = bank.sql("SELECT recording, step, action_type, blocked FROM experience_provenance WHERE id = ?", [exp_id])
    assert rows == [("t1.mcap", 1, "pour", True), ("t1.mcap", 2, "pour", False)]


def test_every_example_query_in_the_docs_runs(history) -> None:
    import re
    from pathlib import Path

    bank, _ = history
    doc = (Path(__file__).parents[2] / "docs" / "memory.md").read_text(encoding="utf-8")
    queries = re.findall(r"```sql\n(.*?)```", doc, re.S)
    assert len(queries) >= 6
    for query in queries:
        bank.sql(query)  # raises BankError with DuckDB's message if a doc example rotted
