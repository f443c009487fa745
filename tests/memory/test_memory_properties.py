"""Properties that are the contract of maintenance and forgetting (Hypothesis).

- Maintenance is idempotent for a repeated identical record: the second time the same record
  comes in it is an UPVOTE of the first, never a second ADD, and the bank holds the same
  records with the same content.
- Forgetting is monotone in trials unused: the more trials a record goes unused, the lower its
  score, never higher; once deleted it stays deleted.
"""

from __future__ import annotations

from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st
from memory_testkit import ph_skill

from memory import ExperienceBank, forgetting

records = st.builds(
    ph_skill,
    initial_ph=st.floats(3.0, 10.0, allow_nan=False).map(lambda x: round(x, 2)),
    g_per_ph=st.floats(0.5, 20.0, allow_nan=False).map(lambda x: round(x, 3)),
    reagent=st.sampled_from(["HCl", "NaOH"]),
    kind=st.sampled_from(["skill", "strategy", "safety"]),
)


def _content(bank: ExperienceBank) -> dict[str, tuple]:
    rows = bank.connection.execute("SELECT id, kind, task, condition, payload, text FROM experiences ORDER BY id").fetchall()
    return {r[0]: tuple(r[1:]) for r in rows}


@settings(max_examples=12, deadline=None)
@given(record=records, success=st.booleans())
def test_a_repeated_identical_record_is_an_upvote_not_a_second_add(record, success) -> None:
    with ExperienceBank(":memory:") as bank:
        first = bank.maintain([record], [], success, "t1")
        assert [c.op for c in first] == ["ADD"]
        before = _content(bank)
        again = replace(record, id=record.id + "-again", trial_id=None)
        second = bank.maintain([again], [], success, "t2")
        assert [(c.op, c.experience_id) for c in second] == [("UPVOTE", record.id)]
        assert _content(bank) == before
        assert bank.get(record.id).score > bank.history(record.id)[0]["score_after"]


@settings(max_examples=50, deadline=None)
@given(score=st.floats(0.1, 5.0), reinforcements=st.integers(0, 30), n=st.integers(0, 60), more=st.integers(1, 60))
def test_forgetting_never_raises_a_score_for_more_unused_trials(score, reinforcements, n, more) -> None:
    assert forgetting.decay(n, reinforcements) >= 0.0
    assert forgetting.decay(n + more, reinforcements) >= forgetting.decay(n, reinforcements)
    assert forgetting.score_after_unused(score, n + more, reinforcements) <= forgetting.score_after_unused(score, n, reinforcements)
    # Reinforced records fade no faster.
    assert forgetting.retention(n, reinforcements + 1) >= forgetting.retention(n, reinforcements)


@settings(max_examples=8, deadline=None)
@given(record=records, score=st.floats(0.2, 5.0).map(lambda x: round(x, 3)), reinforcements=st.integers(0, 4))
def test_a_banked_record_loses_score_every_unused_trial_until_it_is_deleted(record, score, reinforcements) -> None:
    with ExperienceBank(":memory:", max_records=None) as bank:
        bank.add_many([replace(record, score=score, reinforcements=reinforcements)])
        scores = []
        for n in range(1, 13):
            bank.maintain([], [], True, f"t{n}")
            live = bank.connection.execute("SELECT score FROM experiences WHERE id = ?", [record.id]).fetchall()
            scores.append(live[0][0] if live else None)
        alive = [s for s in scores if s is not None]
        assert all(b < a for a, b in zip(alive, alive[1:])), scores
        assert scores[len(alive):] == [None] * (len(scores) - len(alive)), "a deleted record came back"
        for n, s in enumerate(alive, start=1):
            assert abs(s - forgetting.score_after_unused(score, n, reinforcements)) < 1e-9
