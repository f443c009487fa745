"""Regenerate ``ph_trial_events.jsonl``, the scripted event feed of the console's snapshot tests.

The snapshots must not move when the simulator or the planner change, so they replay a fixed
stream recorded from the real lab once: a first pH trial fills an experience bank, and the
first steps of a second trial (which retrieves that experience) are kept, with one unsafe
proposal injected so the Gate pane shows a real block. The stream ends on the gate verdict of
a dispense: the snapshot shows it awaiting approval.

    MUJOCO_GL=egl python tests/labconsole/data/make_trial_events.py
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from agents.safety.approval import ApprovalPolicy, Decision, action_hash
from agents.goals import Goal
from agents.policies.operator import Proposal
from labconsole.session import RunSpec, Session, open_bank, open_lab, run_trial

OUT = Path(__file__).with_name("ph_trial_events.jsonl")
UNSAFE_AT_STEP = 8


class InjectUnsafe:
    """Delegates to the planner, except for one pour of far too much liquid."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name

    def reset(self, goal, method):
        self.inner.reset(goal, method)

    def propose(self, ctx):
        if ctx.step == UNSAFE_AT_STEP:
            act = {"action": "pour", "args": {"target": "beaker", "mass_g": 400.0}}
            return Proposal("pour the whole stock (injected unsafe proposal)", act, json.dumps({"action": act}))
        return self.inner.propose(ctx)


class RiskyApprover:
    """Risky mode with a person who approves whatever they are asked (decisions name the rule)."""

    policy = ApprovalPolicy("risky")

    def decide(self, act, context):
        _, by = self.policy.route(act)
        return Decision("approve", by if by.startswith("rule:allow") else "human", act, action_hash(act))


def slim(events: list[dict]) -> list[dict]:
    """Depth images are ~0.8 MB of base64 each and the console draws only RGB: drop them."""
    out = []
    for e in events:
        if e["type"] == "camera":
            e = {**e, "data": {**e["data"], "depth_u16_b64": ""}}
        out.append(e)
    return out


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        session = Session(open_lab(), open_bank(str(Path(tmp) / "bank.duckdb")))
        try:
            goal = Goal(task="ph", target_ph=5.0)
            run_trial(session, RunSpec(goal=goal, seed=1, camera_events=False))
            events: list[dict] = []
            runner, _ = session.runner(RunSpec(goal=goal, seed=2, max_steps=24), approver=RiskyApprover(), subscribers=[events.append])
            runner.policy = InjectUnsafe(runner.policy)
            runner.run()
        finally:
            session.close()
    # Cut at the gate verdict of the first dispense after the injected block: it is "pending".
    cut = None
    for i, e in enumerate(events):
        if e["type"] == "gate" and e["step"] > UNSAFE_AT_STEP and e["data"]["allowed"]:
            prop = next(p for p in reversed(events[:i]) if p["type"] == "proposal")
            if prop["data"]["action"]["action"] == "dispense":
                cut = i + 1
                break
    if cut is None:
        raise SystemExit("no dispense after the injected block: adjust UNSAFE_AT_STEP")
    with OUT.open("w") as f:
        for e in slim(events[:cut]):
            f.write(json.dumps(e) + "\n")
    print(f"{OUT}: {cut} events")


if __name__ == "__main__":
    main()
