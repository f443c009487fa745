"""Ebbinghaus-style forgetting, counted in maintained trials."""

from __future__ import annotations

import math

import pytest

from memory import ExperienceBank, UnknownExperience
from memory import forgetting

from memory_testkit import ph_skill


def test_retention_is_exp_of_trials_over_strength() -> None:
    assert forgetting.retention(0, 0) == 1.0
    assert forgetting.retention(3, 0) == pytest.approx(math.exp(-1))  # S = 3 trials
    assert forgetting.retention(6, 1) == pytest.approx(math.exp(-1))  # S = 6 after one reinforcement


def test_fresh_record_score_follows_the_pinned_curve() -> None:
    expected = {0: 1.0, 1: 0.9291, 2: 0.8075, 3: 0.6495, 4: 0.4654, 5: 0.2626, 6: 0.0464, 7: -0.1793}
    for trials, score in expected.items():
        assert forgetting.score_after_unused(1.0, trials, 0) == pytest.approx(score, abs=1e-4)


def test_reinforcement_slows_forgetting() -> None:
    assert forgetting.decay(3, 2) < forgetting.decay(3, 0)


def test_unused_record_decays_each_trial_and_is_deleted_below_zero(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t0")
    for n in range(1, 7):
        changes = bank.maintain([], [], True, f"t{n}")
        assert [c.op for c in changes] == ["DECAY"]
        assert bank.get(exp.id).score == pytest.approx(forgetting.score_after_unused(1.0, n, 0))
    changes = bank.maintain([], [], True, "t7")
    assert [c.op for c in changes] == ["DECAY", "DELETE"]
    with pytest.raises(UnknownExperience):
        bank.get(exp.id)


def test_useful_use_resets_the_forgetting_clock(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t0")
    bank.maintain([], [], True, "t1")
    bank.maintain([], [exp.id], True, "t2")  # reinforced: S = 6, gap back to 0
    score_after_use = bank.get(exp.id).score
    bank.maintain([], [], True, "t3")
    assert bank.get(exp.id).score == pytest.approx(score_after_use - forgetting.decay(1, 1))


def _trial(bank: ExperienceBank, trial_id: str, task: str) -> None:
    bank.record_trial(trial_id, task, "labevolver", "scripted", 1, "lab-1", {"task": task})


def test_a_record_forgets_only_over_trials_of_its_own_task(bank: ExperienceBank) -> None:
    """In a mixed stream a pH record is not 'unused' while the lab pours: pour trials leave
    it alone, and its gap counts only the pH trials since it was last useful."""
    exp = ph_skill()
    _trial(bank, "ph-0", "ph")
    bank.maintain([exp], [], True, "ph-0")
    for n in range(1, 6):
        _trial(bank, f"pour-{n}", "pour")
        changes = bank.maintain([], [], True, f"pour-{n}")
        assert [c.op for c in changes] == []
    assert bank.get(exp.id).score == pytest.approx(1.0)
    for n in range(1, 4):
        _trial(bank, f"ph-{n}", "ph")
        changes = bank.maintain([], [], True, f"ph-{n}")
        assert [c.op for c in changes] == ["DECAY"]
        assert f"not useful for {n} ph trial(s)" in changes[0].reason
    assert bank.get(exp.id).score == pytest.approx(forgetting.score_after_unused(1.0, 3, 0))
