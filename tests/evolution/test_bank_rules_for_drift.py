"""The three bank rules the evolution loop relies on (small additions to `memory`).

- informational payload keys (``_...``) are stored but never compared;
- an extractor's ``_rtol`` tightens when two payloads contradict;
- a record used by a trial whose own measurements contradict it is weakened, not reinforced;
- ``forgetting=False`` turns decay off (for the memory-growth benchmark).
"""

from __future__ import annotations

import pytest

from memory import Experience, ExperienceBank
from memory.similarity import payload_agreement


def _skill(k: float, *, error: float = 0.05, rtol: float | None = 0.08, trial: str = "t1") -> Experience:
    payload = {"reagent": "HCl", "k": k, "_first_dose_error_ph": error}
    if rtol is not None:
        payload["_rtol"] = rtol
    return Experience(kind="skill", task="ph", condition={"task": "ph", "lab_id": "lab-1", "reagent": "HCl"},
                      payload=payload, text=f"HCl acts as {k:.3f} of its label", trial_id=trial)


def test_informational_keys_do_not_make_two_equal_strengths_disagree() -> None:
    a = {"k": 0.90, "_first_dose_error_ph": 0.02}
    b = {"k": 0.90, "_first_dose_error_ph": 0.60}
    assert payload_agreement(a, b) == "same"


def test_declared_rtol_turns_a_12_percent_difference_into_a_contradiction() -> None:
    assert payload_agreement({"k": 0.88}, {"k": 1.0}) == "similar"  # default tolerance 25 %
    assert payload_agreement({"k": 0.88, "_rtol": 0.08}, {"k": 1.0, "_rtol": 0.08}) == "contradicts"
    assert payload_agreement({"k": 0.95, "_rtol": 0.08}, {"k": 1.0, "_rtol": 0.08}) == "similar"


def test_used_record_contradicted_by_a_successful_trial_is_downvoted_not_upvoted() -> None:
    with ExperienceBank(":memory:") as bank:
        bank.maintain([_skill(0.88, trial="t1")], [], True, "t1")
        stale = bank.sql("SELECT id FROM experiences")[1][0][0]
        bank.maintain([_skill(0.89, trial="t2")], [stale], True, "t2")  # confirmed: 1.0 -> 2.0
        before = bank.get(stale).score
        changes = bank.maintain([_skill(1.05, trial="t3")], [stale], True, "t3")  # a new bottle
        ops = [(c.op, c.experience_id) for c in changes if c.op != "DECAY"]
        assert ("UPVOTE", stale) not in ops
        assert ops.count(("DOWNVOTE", stale)) == 2  # the outcome and the contradiction
        assert any(op == "ADD" for op, _ in ops)
        assert bank.get(stale).score <= before - 1.0
        assert bank.get(stale).failures == 1


def test_used_record_confirmed_by_a_successful_trial_is_still_upvoted() -> None:
    with ExperienceBank(":memory:") as bank:
        bank.maintain([_skill(0.90, trial="t1")], [], True, "t1")
        rec = bank.sql("SELECT id FROM experiences")[1][0][0]
        changes = bank.maintain([_skill(0.92, trial="t2")], [rec], True, "t2")
        ops = [(c.op, c.experience_id) for c in changes]
        assert ("UPVOTE", rec) in ops and ("UPDATE", rec) in ops


def test_forgetting_off_keeps_unused_records_at_their_score() -> None:
    with ExperienceBank(":memory:", forgetting=False) as bank:
        bank.maintain([_skill(0.90)], [], True, "t1")
        for i in range(10):
            changes = bank.maintain([], [], True, f"t{i + 2}")
            assert not [c for c in changes if c.op == "DECAY"]
        assert bank.stats()["experiences"] == 1
    with ExperienceBank(":memory:") as bank:
        bank.maintain([_skill(0.90)], [], True, "t1")
        for i in range(10):
            bank.maintain([], [], True, f"t{i + 2}")
        assert bank.stats()["experiences"] == 0


def test_informational_keys_take_the_newest_value_on_merge() -> None:
    with ExperienceBank(":memory:") as bank:
        bank.maintain([_skill(0.90, error=0.5, trial="t1")], [], True, "t1")
        newer = _skill(0.92, error=-0.1, trial="t2")
        newer.payload["_noted_at"] = 123.0
        bank.maintain([newer], [], True, "t2")
        (rec,) = [bank.get(r[0]) for r in bank.sql("SELECT id FROM experiences")[1]]
        assert rec.payload["k"] == pytest.approx(0.91)  # an estimate: running mean
        assert rec.payload["_first_dose_error_ph"] == -0.1 and rec.payload["_noted_at"] == 123.0  # newest


def test_score_is_capped_so_a_long_confirmed_record_loses_to_contradiction_in_a_few_trials() -> None:
    from memory.maintenance import MAX_SCORE

    with ExperienceBank(":memory:") as bank:
        bank.maintain([_skill(0.90, trial="t0")], [], True, "t0")
        rec = bank.sql("SELECT id FROM experiences")[1][0][0]
        for i in range(1, 30):  # confirmed and used in 29 successful trials
            bank.maintain([_skill(0.90, trial=f"t{i}")], [rec], True, f"t{i}")
        assert bank.get(rec).score == MAX_SCORE and bank.get(rec).reinforcements >= 29
        for i in range(30, 36):  # a new bottle: every trial now contradicts it
            bank.maintain([_skill(1.10, trial=f"t{i}")], [rec], True, f"t{i}")
        assert rec not in {r[0] for r in bank.sql("SELECT id FROM experiences")[1]}
