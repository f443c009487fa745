"""Maintenance: ADD / UPDATE / UPVOTE / DOWNVOTE and outcome feedback."""

from __future__ import annotations

from dataclasses import replace

import pytest

from memory import BankError, Experience, ExperienceBank, UnknownExperience
from memory import forgetting, maintenance as m
from memory.records import new_experience_id

from memory_testkit import ops, ph_skill


def test_new_experience_is_added_with_initial_score(bank: ExperienceBank) -> None:
    exp = ph_skill(trial_id="t1", step_first=2, step_last=7)
    changes = bank.maintain([exp], [], True, "t1")
    assert ops(changes) == [("ADD", exp.id)]
    stored = bank.get(exp.id)
    assert stored.score == m.INITIAL_SCORE
    assert (stored.trial_id, stored.step_first, stored.step_last) == ("t1", 2, 7)


def test_same_condition_and_payload_upvotes_instead_of_duplicating(bank: ExperienceBank) -> None:
    first = ph_skill()
    bank.maintain([first], [], True, "t1")
    changes = bank.maintain([ph_skill(initial_ph=6.85)], [], True, "t2")
    assert ops(changes) == [("UPVOTE", first.id)]
    assert bank.get(first.id).score == m.INITIAL_SCORE + m.UPVOTE_DELTA
    assert bank.stats()["experiences"] == 1


def test_the_same_finding_with_a_newer_informational_value_carries_it_over(bank: ExperienceBank) -> None:
    """The same strength confirmed by a trial whose first pour lost less: the record keeps one
    copy, is reinforced as by an upvote, and its informational keys are the newest trial's."""
    first = replace(ph_skill(), payload={"g_per_ph": 4.0, "_first_pour_loss_g": 0.16})
    bank.maintain([first], [], True, "t1")
    newer = replace(ph_skill(initial_ph=6.85), payload={"g_per_ph": 4.02, "_first_pour_loss_g": 0.07})
    changes = bank.maintain([newer], [], True, "t2")
    assert ops(changes) == [("UPDATE", first.id)]
    stored = bank.get(first.id)
    assert stored.payload["_first_pour_loss_g"] == 0.07
    assert stored.score == m.INITIAL_SCORE + m.UPVOTE_DELTA
    assert bank.stats()["experiences"] == 1
    # Nothing new in it: a plain upvote, the record as it was.
    again = replace(ph_skill(initial_ph=6.9), payload={"g_per_ph": stored.payload["g_per_ph"], "_first_pour_loss_g": 0.07})
    assert ops(bank.maintain([again], [], True, "t3")) == [("UPVOTE", first.id)]
    assert bank.get(first.id).payload == stored.payload
    bank.close()


def test_similar_payload_updates_with_running_mean(bank: ExperienceBank) -> None:
    first = ph_skill(initial_ph=6.8, g_per_ph=4.0)
    bank.maintain([first], [], True, "t1")
    bank.maintain([ph_skill(initial_ph=6.9, g_per_ph=4.6)], [], True, "t2")
    changes = bank.maintain([ph_skill(initial_ph=7.0, g_per_ph=4.4)], [], True, "t3")
    assert ops(changes)[0] == ("UPDATE", first.id)
    merged = bank.get(first.id)
    assert merged.payload["g_per_ph"] == pytest.approx((4.0 + 4.6 + 4.4) / 3)
    assert merged.condition["initial_ph"] == pytest.approx((6.8 + 6.9 + 7.0) / 3)
    assert merged.merges == 3 and merged.reinforcements == 2


def test_contradicting_payload_downvotes_old_and_adds_new(bank: ExperienceBank) -> None:
    old = ph_skill(g_per_ph=4.0)
    bank.maintain([old], [], True, "t1")
    new = ph_skill(g_per_ph=6.0)  # a new, stronger acid bottle: 50 % off
    changes = bank.maintain([new], [], True, "t2")
    assert ops(changes)[:2] == [("DOWNVOTE", old.id), ("ADD", new.id)]
    # Contradicted, and not useful this trial, so it also decays one step.
    expected = m.INITIAL_SCORE + m.DOWNVOTE_DELTA - forgetting.decay(1, 0)
    assert bank.get(old.id).score == pytest.approx(expected)


def test_other_reagent_is_a_separate_record_not_a_contradiction(bank: ExperienceBank) -> None:
    hcl = ph_skill(reagent="HCl", g_per_ph=4.0)
    bank.maintain([hcl], [], True, "t1")
    changes = bank.maintain([ph_skill(reagent="acetic acid", g_per_ph=9.0)], [], True, "t2")
    assert [c.op for c in changes if c.op != "DECAY"] == ["ADD"]
    assert bank.get(hcl.id).score == pytest.approx(m.INITIAL_SCORE - forgetting.decay(1, 0))


def test_distant_initial_ph_is_a_separate_record(bank: ExperienceBank) -> None:
    bank.maintain([ph_skill(initial_ph=6.8)], [], True, "t1")
    changes = bank.maintain([ph_skill(initial_ph=9.5)], [], True, "t2")
    assert [c.op for c in changes if c.op != "DECAY"] == ["ADD"]


def test_used_records_are_reinforced_by_success(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    changes = bank.maintain([], [exp.id], True, "t2")
    assert ops(changes) == [("UPVOTE", exp.id)]  # useful this trial: no decay
    stored = bank.get(exp.id)
    assert (stored.uses, stored.successes, stored.reinforcements) == (1, 1, 1)
    assert stored.score == m.INITIAL_SCORE + m.UPVOTE_DELTA


def test_used_records_are_weakened_by_failure_and_decay(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    changes = bank.maintain([], [exp.id], False, "t2")
    assert [c.op for c in changes] == ["DOWNVOTE", "DECAY"]
    assert bank.get(exp.id).failures == 1


def test_human_veto_downvotes_and_can_delete(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    first = bank.feedback([exp.id], vote=-1, reason="human veto: too much acid", trial_id="t2", step=3)
    assert [(c.op, c.delta) for c in first] == [("DOWNVOTE", -m.FEEDBACK_STEP)]
    assert bank.history(exp.id)[-1]["step"] == 3
    bank.feedback([exp.id], vote=-1, reason="human veto: again")
    third = bank.feedback([exp.id], vote=-1, reason="human veto: once more")
    assert [c.op for c in third] == ["DOWNVOTE", "DELETE"]
    with pytest.raises(UnknownExperience):
        bank.get(exp.id)


def test_feedback_on_unknown_id_says_so_and_changes_nothing(bank: ExperienceBank) -> None:
    with pytest.raises(UnknownExperience, match="exp-nope"):
        bank.feedback(["exp-nope"])
    assert bank.stats()["events"] == 0


def test_bank_stays_bounded_by_dropping_lowest_scores() -> None:
    bank = ExperienceBank(":memory:", max_records=2)
    a, b, c = (ph_skill(initial_ph=p, g_per_ph=g) for p, g in ((4.0, 1.0), (6.0, 2.0), (8.0, 3.0)))
    bank.maintain([a, b], [], True, "t1")
    bank.maintain([], [a.id], True, "t2")  # a is now the strongest
    changes = bank.maintain([c], [], True, "t3")
    deleted = [c.experience_id for c in changes if c.op == "DELETE"]
    assert deleted == [b.id]  # b decayed for two trials, c is new
    assert bank.stats()["experiences"] == 2


def test_maintain_is_one_transaction(bank: ExperienceBank, monkeypatch: pytest.MonkeyPatch) -> None:
    bank.maintain([ph_skill()], [], True, "t1")
    before = bank.stats()

    def broken(*_: object) -> list:
        raise RuntimeError("disk full")

    from memory import bookkeeping

    monkeypatch.setattr(bookkeeping, "forget_unused", broken)
    with pytest.raises(RuntimeError):
        bank.maintain([ph_skill(initial_ph=9.0)], [], True, "t2")
    assert bank.stats() == before


def test_read_only_bank_refuses_writes(tmp_path) -> None:
    path = tmp_path / "bank.duckdb"
    ExperienceBank(path).close()
    ro = ExperienceBank(path, read_only=True)
    with pytest.raises(BankError, match="read_only"):
        ro.maintain([ph_skill()], [], True, "t1")
    ro.close()


def test_trial_ids_must_be_unique(bank: ExperienceBank) -> None:
    bank.record_trial("t1", "ph", "labevolver", "scripted", 1, "lab-1", {"target_ph": 5.0})
    with pytest.raises(BankError, match="already recorded"):
        bank.record_trial("t1", "ph", "labevolver", "scripted", 1, "lab-1", {"target_ph": 5.0})


def test_nested_payload_values_are_compared_leaf_by_leaf(bank: ExperienceBank) -> None:
    first = ph_skill(kind="strategy")
    first.payload = {"total_g": {"HCl": 1.2}, "additions": 3}
    bank.maintain([first], [], True, "t1")
    differs = ph_skill(kind="strategy")
    differs.payload = {"total_g": {"HCl": 1.9}, "additions": 3}
    changes = bank.maintain([differs], [], True, "t2")
    assert [c.op for c in changes][:2] == ["DOWNVOTE", "ADD"]


def test_store_all_bank_adds_every_experience_without_merging() -> None:
    """merge=False is the store-all bank of the paper's memory table: the same experience twice
    is two records (a merging bank upvotes the first instead)."""
    bank = ExperienceBank(":memory:", forgetting=False, max_records=None, merge=False)
    first, second = ph_skill(), ph_skill(initial_ph=6.85)
    bank.maintain([first], [], True, "t1")
    changes = bank.maintain([second], [], True, "t2")
    assert ops(changes) == [("ADD", second.id)]
    assert bank.stats()["experiences"] == 2 and bank.stats()["merge"] is False
    bank.close()


def _safety_rule(code: str = "phys.overflow") -> Experience:
    return Experience(kind="safety", task="ph", condition={"task": "ph", "lab_id": "lab-1", "action": "add_reagent", "code": code},
                      payload={"check": "beaker volume after the addition", "remedy": "add at most 40 g"},
                      text="before add_reagent: the beaker must hold the addition", goal_text="pH 5")


@pytest.mark.parametrize("tripped, op", [(False, "UPVOTE"), (True, "DOWNVOTE")])
def test_a_safety_record_is_judged_by_its_own_rule_in_a_failed_trial(bank: ExperienceBank, tripped: bool, op: str) -> None:
    """A failed trial weakens the records it used, except a safety record whose rule no step
    tripped: the trial failed for another reason, and that record kept its block away."""
    rule = _safety_rule()
    bank.maintain([rule], [], True, "t1")
    bank.record_trial("t2", "ph", "labevolver", "scripted", 2, "lab-1", {"task": "ph"})
    code = "phys.overflow" if tripped else "phys.reach"
    bank.record_step("t2", 1, {"name": "add_reagent"}, {"allowed": False, "layer": "physical", "code": code}, {})
    bank.finish_trial("t2", False, {})
    changes = bank.maintain([], [rule.id], False, "t2")
    assert [c.op for c in changes if c.experience_id == rule.id][0] == op


def test_new_ids_sort_in_creation_order_so_ties_break_the_same_way_in_every_run() -> None:
    """Matching, retrieval and forgetting break ties by id: the order must be the records'
    creation order (the same in every run of a seeded stream), not a random one."""
    ids = [new_experience_id() for _ in range(2000)]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    first, second = ph_skill(), ph_skill()
    assert first.id < second.id
