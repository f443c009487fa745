"""The Observer knows what a beaker holds from the sheet's note and the balance, not from where
it stands: an empty beaker on the balance is not the 50 g sample."""

from __future__ import annotations

from agents.goals import Goal
from agents.perception.observer import Observer


def _sheet(**beaker):
    return [{"id": "beaker", "kind": "beaker", "capacity_ml": 100.0, "location": "balance", **beaker},
            {"id": "source_beaker", "kind": "beaker", "capacity_ml": 250.0, "location": "bench", "liquid": "water"}]


def test_a_beaker_noted_empty_holds_nothing_and_a_sample_its_noted_volume():
    assert Observer(_sheet(contents="empty"))._contents_g(_sheet(contents="empty")[0]) == 0.0
    assert Observer(_sheet())._contents_g(_sheet(contents="sample", sample_ml=30.0)[0]) == 30.0
    # Nothing noted: unknown, not the protocol's sample.
    assert Observer(_sheet())._contents_g(_sheet()[0]) is None
    # An unweighed source of a liquid stays unknown.
    assert Observer(_sheet())._contents_g(_sheet()[1]) is None


def test_pouring_45_g_into_the_empty_beaker_is_not_blocked_as_an_overflow():
    from labconsole.session import RunSpec, Session, open_lab, run_trial

    events: list[dict] = []
    session = Session(open_lab())
    try:
        r = run_trial(session, RunSpec(goal=Goal(task="pour", liquid="water", target_mass_g=45.0), method="inner", seed=1, camera_events=False), subscribers=[events.append])
    finally:
        session.close()
    blocks = [e["data"]["code"] for e in events if e["type"] == "gate" and not e["data"]["allowed"]]
    assert "phys.overflow" not in blocks and r.gate_intercepts == 0
    # The pour happened (what this test is about). Its accuracy is the gains': held by the pads,
    # not by a lagging weld, the source's onset surge is steeper and Inner-only's one gain set
    # lands 45 g at +1.3 g (docs/simulator.md, grasps).
    assert r.additions == 1 and abs(r.final["mass_g"] - 45.0) < 2.0, r.report
