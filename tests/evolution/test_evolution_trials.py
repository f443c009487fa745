"""The outer loop through real trials: TrialRunner on the chemistry bench, one bank across trials.

The chemistry bench keeps what experience is about (the lab's hidden bottles, the PHREEQC
chemistry, the agent's own RGB-D perception) and drops the robot physics, so a trial takes
about a second.
"""

from __future__ import annotations

from typing import Any

import pytest

from agents.safety.approval import AutoApprover, Decision, action_hash
from agents.goals import Goal
from agents.policies.planner import PlannerPolicy
from agents.evolution.outer import OuterLoop
from agents.evolution.strategist import Strategist
from agents.loop.trial import TrialConfig, TrialRunner
from sim.benches.chemistry import ChemistryBench
from memory import ExperienceBank

GOAL = Goal(task="ph", target_ph=5.0)


@pytest.fixture
def bench() -> ChemistryBench:
    return ChemistryBench(lab_id="lab-t", profile_seed=3)


@pytest.fixture
def bank():
    b = ExperienceBank(":memory:")
    yield b
    b.close()


class Trial:
    def __init__(self, runner: TrialRunner, events: list[dict[str, Any]]):
        self.runner, self.events = runner, events
        self.result = runner.run()

    def of(self, kind: str) -> list[dict[str, Any]]:
        return [e["data"] for e in self.events if e["type"] == kind]

    @property
    def first_dose_error(self) -> float:
        after = next(r for r in self.runner.state.readings if r.after_additions == 1)
        return after.ph - GOAL.target_ph

    def memory(self, op: str) -> list[dict[str, Any]]:
        return [m for m in self.of("memory") if m["op"] == op]


def hcl_skill(bank: ExperienceBank) -> tuple[str, float]:
    """The one live HCl strength record (id, k)."""
    (row,) = bank.sql("SELECT id, (payload->>'k')::DOUBLE FROM experiences WHERE kind = 'skill' AND payload->>'reagent' = 'HCl'")[1]
    return row


def run(bench: ChemistryBench, bank: ExperienceBank, seed: int, method: str = "labevolver", approver: Any = None) -> Trial:
    events: list[dict[str, Any]] = []
    cfg = TrialConfig(goal=GOAL, method=method, seed=seed, lab_id="lab-t", camera_events=False)
    after = OuterLoop(Strategist(), bank) if method == "labevolver" else None
    runner = TrialRunner(bench, PlannerPolicy(), cfg, bank=bank, after=after, approver=approver, subscribers=[events.append])
    return Trial(runner, events)


def test_second_trial_retrieves_and_uses_the_first_trials_experience(bench, bank) -> None:
    first = run(bench, bank, seed=1)
    added = {m["experience_id"] for m in first.memory("ADD")}
    skill_id = hcl_skill(bank)[0]
    assert skill_id in added

    second = run(bench, bank, seed=2)
    retrieved = {i for r in second.of("retrieval") for i in r["ids"]}
    assert added <= retrieved
    used = {i for p in second.of("proposal") for i in p["used_experience"]}
    assert skill_id in used
    assert abs(second.first_dose_error) < abs(first.first_dose_error) / 3
    assert second.result.additions <= first.result.additions
    assert any(m["op"] == "UPVOTE" and m["experience_id"] == skill_id for m in second.of("memory"))


def test_inner_only_with_the_same_bank_neither_retrieves_nor_learns(bench, bank) -> None:
    run(bench, bank, seed=1)
    inner = run(bench, bank, seed=2, method="inner")
    assert inner.of("retrieval") == [] and inner.of("memory") == []
    assert not any(p["used_experience"] for p in inner.of("proposal"))


def test_new_bottle_stale_strength_is_noticed_downvoted_and_loses_to_the_fresh_one(bench, bank) -> None:
    run(bench, bank, seed=1)
    run(bench, bank, seed=2)
    stale_id, stale_k = hcl_skill(bank)

    bench.profile.stocks["HCl"].true_molar *= 1.3  # a new, stronger bottle (the agent is not told)
    drifted = run(bench, bank, seed=3)
    notes = [p for p in drifted.of("proposal") if p["action"]["action"] == "note"]
    assert notes and "stale" in notes[0]["intent"] and stale_id in notes[0]["action"]["args"]["text"]
    reasons = [m["reason"] for m in drifted.memory("DOWNVOTE") if m["experience_id"] == stale_id]
    assert any("contradicted by" in r for r in reasons) and any("whose own measurements contradict it" in r for r in reasons)
    assert not any(m["experience_id"] == stale_id for m in drifted.memory("UPVOTE"))
    fresh = bank.sql("SELECT id, (payload->>'k')::DOUBLE, (payload->>'_replaces_k')::DOUBLE FROM experiences "
                     "WHERE kind = 'skill' AND payload->>'reagent' = 'HCl' AND id <> ?", [stale_id])[1]
    assert len(fresh) == 1
    fresh_id, fresh_k, replaces = fresh[0]
    assert fresh_k == pytest.approx(stale_k * 1.3, rel=0.06)
    assert replaces == pytest.approx(stale_k, rel=0.08)  # within the stale record's tolerance: it names it

    after = run(bench, bank, seed=4)
    assert abs(after.first_dose_error) < abs(drifted.first_dose_error) / 2
    assert any(m["experience_id"] == fresh_id for m in after.memory("UPVOTE"))


class VetoFirstPour:
    """A person who vetoes the first pour with a reason, and approves everything else."""

    def __init__(self, reason: str):
        self.reason, self.vetoed = reason, False
        self.auto = AutoApprover()

    def decide(self, act: dict[str, Any], context: dict[str, Any]) -> Decision:
        if act["action"] == "pour" and not self.vetoed:
            self.vetoed = True
            return Decision("veto", "human", act, action_hash(act), self.reason)
        return self.auto.decide(act, context)


def test_veto_downvotes_the_experience_behind_the_action_and_becomes_safety_experience(bench, bank) -> None:
    run(bench, bank, seed=1)
    skill_id = hcl_skill(bank)[0]
    score_before = bank.get(skill_id).score

    vetoed = run(bench, bank, seed=2, approver=VetoFirstPour("pour it in two halves near the balance"))
    (decision,) = [d for d in vetoed.of("decision") if d["kind"] == "veto"]
    assert decision["by"] == "human"
    vetoed_pour = next(p for p in vetoed.of("proposal") if p["action"]["action"] == "pour")
    veto_votes = {m["experience_id"] for m in vetoed.memory("DOWNVOTE") if m["reason"].startswith("human veto: pour it in two halves")}
    assert skill_id in veto_votes and veto_votes == set(vetoed_pour["used_experience"])
    assert any(h["reason"].startswith("human veto") for h in bank.history(skill_id))
    # A clean success would have added 1.0 (a record the failed trial wore out is gone).
    live = {r[0] for r in bank.sql("SELECT id FROM experiences")[1]}
    assert skill_id not in live or bank.get(skill_id).score < score_before + 1.0

    rows = bank.sql("SELECT text, condition->>'reason', payload->>'code' FROM experiences WHERE kind = 'safety'")[1]
    assert any(t.startswith("A person vetoed pour: pour it in two halves near the balance") and r == "pour it in two halves near the balance" and c == "human.veto"
               for t, r, c in rows)
    # A veto is a block with a person's reason: the vetoed pour is not proposed to them again.
    pours = [p["action"] for p in vetoed.of("proposal") if p["action"]["action"] == "pour"]
    assert pours[1] != pours[0] and pours[1]["args"]["mass_g"] < pours[0]["args"]["mass_g"]


class EditFirstPour:
    """A person who edits the first pour (same pour, a little less), and approves the rest."""

    def __init__(self) -> None:
        self.edited = False

    def decide(self, act, context):
        if act["action"] == "pour" and not self.edited:
            self.edited = True
            new = {"action": "pour", "args": {**act["args"], "mass_g": round(act["args"]["mass_g"] * 0.9, 3)}}
            return Decision("edit", "human", new, action_hash(new), "pour a little less")
        return Decision("approve", "rule:test", act, action_hash(act))


def test_an_edit_downvotes_the_experience_behind_the_edited_action(bench, bank) -> None:
    run(bench, bank, seed=1)
    edited = run(bench, bank, seed=2, approver=EditFirstPour())
    pour = next(p for p in edited.of("proposal") if p["action"]["action"] == "pour")
    votes = {m["experience_id"] for m in edited.memory("DOWNVOTE") if m["reason"].startswith("human edit: pour a little less")}
    assert pour["used_experience"] and votes == set(pour["used_experience"])
