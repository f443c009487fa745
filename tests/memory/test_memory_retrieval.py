"""State-paired retrieval: goal text, lab state and score, top-K per kind."""

from __future__ import annotations

import json
import random
import subprocess
import sys

import pytest

from memory import Experience, ExperienceBank
from memory.embedding import EMBEDDING_DIM, embed

from memory_testkit import ph_skill

GOAL = "bring the beaker to pH 5.0 ± 0.2"


def test_same_text_different_conditions_rank_by_condition(bank: ExperienceBank) -> None:
    near, far = ph_skill(initial_ph=6.8), ph_skill(initial_ph=8.5)
    other_reagent = ph_skill(initial_ph=6.8, reagent="acetic acid")
    bank.add_many([far, other_reagent, near])
    hits = bank.retrieve("ph", GOAL, {"initial_ph": 6.9, "reagent": "HCl"}, kinds=["skill"])
    assert [h.experience.id for h in hits] == [near.id, far.id, other_reagent.id]
    assert hits[0].parts["goal"] == pytest.approx(hits[1].parts["goal"])  # text tied
    assert hits[0].parts["state"] > hits[1].parts["state"]


def test_goal_text_ranks_when_state_is_tied(bank: ExperienceBank) -> None:
    ph = ph_skill()
    pour = ph_skill(text="pour 20 g olive oil slowly")
    pour.goal_text = "pour 20 g of olive oil"
    bank.add_many([pour, ph])
    hits = bank.retrieve("ph", GOAL, {"initial_ph": 6.8}, kinds=["skill"])
    assert [h.experience.id for h in hits] == [ph.id, pour.id]


def test_results_are_top_k_per_kind_and_task_only(bank: ExperienceBank) -> None:
    records = [ph_skill(initial_ph=4 + i * 0.5, kind=kind) for i in range(6) for kind in ("skill", "safety")]
    pour = Experience(kind="skill", task="pour", condition={"liquid": "water"}, payload={}, text=GOAL)
    bank.add_many(records + [pour])
    hits = bank.retrieve("ph", GOAL, {"initial_ph": 6.8}, k=2)
    assert [h.experience.kind for h in hits] == ["skill", "skill", "safety", "safety"]
    assert pour.id not in {h.experience.id for h in hits}


def test_retrieval_is_logged_with_trial_and_step(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.add_many([exp])
    bank.retrieve("ph", GOAL, {"initial_ph": 6.8}, trial_id="t9", step=4)
    _, rows = bank.sql("SELECT trial_id, step, experience_ids, k FROM retrievals")
    assert rows == [("t9", 4, [exp.id], 5)]


def test_returned_records_are_copies(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.add_many([exp])
    bank.retrieve("ph", GOAL, {})[0].experience.payload["g_per_ph"] = 99.0
    assert bank.retrieve("ph", GOAL, {})[0].experience.payload["g_per_ph"] == 4.0


def test_numpy_index_ranks_exactly_like_the_sql_ranking() -> None:
    # > 2048 rows of one kind, so the index's bounded (pruned) path is the one exercised.
    rng = random.Random(7)
    texts = ["add acid in small steps", "first add ~8 g acid, then re-measure", "stir 30 s before reading"]
    records = [
        ph_skill(initial_ph=round(rng.uniform(3, 10), 2), reagent=rng.choice(["HCl", "acetic acid"]),
                 text=rng.choice(texts), score=round(rng.uniform(0, 3), 2))
        for _ in range(3000)
    ]
    bank = ExperienceBank(":memory:", max_records=None)
    bank.add_many(records)
    for q in (6.8, 4.2, 9.9):
        feats = {"initial_ph": q, "reagent": "HCl", "target_ph": 5.0}
        fast = bank.retrieve("ph", GOAL, feats, k=7, kinds=["skill"], log=False)
        slow = bank.retrieve_sql("ph", GOAL, feats, k=7, kinds=["skill"])
        assert [h.experience.id for h in fast] == [h.experience.id for h in slow]
        assert [h.score for h in fast] == pytest.approx([h.score for h in slow], abs=1e-5)
    bank.close()


def test_index_follows_maintenance_changes(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.maintain([exp], [], True, "t1")
    assert bank.retrieve("ph", GOAL, {})[0].experience.score == 1.0
    bank.maintain([], [exp.id], True, "t2")
    assert bank.retrieve("ph", GOAL, {})[0].experience.score == 1.5


def test_embedding_is_unit_length_and_identical_across_processes() -> None:
    here = embed(GOAL)
    assert here.shape == (EMBEDDING_DIM,) and float(here @ here) == pytest.approx(1.0, abs=1e-6)
    code = f"import json; from memory.embedding import embed; print(json.dumps(embed({GOAL!r}).tolist()))"
    there = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    assert here.tolist() == there


def test_unknown_kind_lists_the_valid_ones(bank: ExperienceBank) -> None:
    with pytest.raises(ValueError, match="skill"):
        bank.retrieve("ph", GOAL, {}, kinds=["skils"])


def test_unknown_feature_values_are_ignored_not_matched(bank: ExperienceBank) -> None:
    exp = ph_skill()
    bank.add_many([exp])
    (hit,) = bank.retrieve("ph", GOAL, {"initial_ph": 6.8, "initial_ec_us_cm": None}, kinds=["skill"])
    assert hit.parts["state"] == pytest.approx(1.0)
    (same,) = bank.retrieve_sql("ph", GOAL, {"initial_ph": 6.8, "initial_ec_us_cm": None}, kinds=["skill"])
    assert same.score == pytest.approx(hit.score, abs=1e-5)
