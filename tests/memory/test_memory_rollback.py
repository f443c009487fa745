"""History and rollback: every change is an event, and any event can be undone."""

from __future__ import annotations

import pytest

from memory import BankError, ExperienceBank, UnknownExperience

from memory_testkit import ph_skill


def _event(bank: ExperienceBank, exp_id: str, op: str) -> dict:
    return next(e for e in bank.history(exp_id) if e["op"] == op)


def test_history_lists_every_change_in_order(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    bank.maintain([ph_skill(g_per_ph=4.4)], [], True, "t2")
    bank.maintain([], [], True, "t3")
    assert [e["op"] for e in bank.history(exp.id)] == ["ADD", "UPDATE", "DECAY"]
    assert [e["trial_id"] for e in bank.history(exp.id)] == ["t1", "t2", "t3"]


def test_rollback_of_update_restores_previous_payload(bank: ExperienceBank) -> None:
    exp = ph_skill(g_per_ph=4.0)
    bank.maintain([exp], [], True, "t1")
    bank.maintain([ph_skill(g_per_ph=4.4)], [], True, "t2")
    update = _event(bank, exp.id, "UPDATE")
    change = bank.rollback(update["event_id"])
    restored = bank.get(exp.id)
    assert restored.payload == {"g_per_ph": 4.0} and restored.merges == 1 and restored.score == 1.0
    assert change.op == "ROLLBACK"
    last = bank.history(exp.id)[-1]
    assert (last["op"], last["undoes"]) == ("ROLLBACK", update["event_id"])


def test_rollback_of_delete_revives_the_record_and_retrieval_sees_it(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t0")
    for n in range(1, 8):
        bank.maintain([], [], True, f"t{n}")
    with pytest.raises(UnknownExperience):
        bank.get(exp.id)
    delete = _event(bank, exp.id, "DELETE")
    bank.rollback(delete["event_id"])
    # Exactly the state before the DELETE (a negative score); it stays until the next maintain.
    assert bank.get(exp.id).score == pytest.approx(delete["before"]["score"])
    hits = bank.retrieve("ph", "bring the beaker to pH 5.0", {"initial_ph": 6.8}, kinds=["skill"])
    assert [h.experience.id for h in hits] == [exp.id]


def test_rollback_of_add_removes_the_record(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    bank.rollback(_event(bank, exp.id, "ADD")["event_id"])
    with pytest.raises(UnknownExperience):
        bank.get(exp.id)
    assert bank.retrieve("ph", "pH 5", {"initial_ph": 6.8}) == []


def test_rollback_of_decay_gives_the_score_back(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    bank.maintain([], [], True, "t2")
    bank.rollback(_event(bank, exp.id, "DECAY")["event_id"])
    assert bank.get(exp.id).score == pytest.approx(1.0)


def test_rollback_of_decay_on_a_deleted_record_says_what_to_do(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t0")
    for n in range(1, 8):
        bank.maintain([], [], True, f"t{n}")
    with pytest.raises(BankError, match="roll back its DELETE event first"):
        bank.rollback(_event(bank, exp.id, "DECAY")["event_id"])


def test_rollback_of_unknown_event_says_how_to_find_events(bank: ExperienceBank) -> None:
    with pytest.raises(UnknownExperience, match="memory history"):
        bank.rollback(999)
