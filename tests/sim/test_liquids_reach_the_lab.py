"""``--liquid`` reaches the simulator, and unknown liquids are refused with the known ones."""

from __future__ import annotations

import subprocess
import sys

import pytest

from agents.goals import POUR_LIQUIDS as AGENT_LIQUIDS
from agents.goals import Goal
from sim.scenarios import POUR_LIQUIDS as SIM_LIQUIDS


def test_agent_and_simulator_know_the_same_liquids():
    assert AGENT_LIQUIDS == SIM_LIQUIDS


def test_an_unknown_liquid_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="honey.*water, sucrose_50, olive_oil"):
        Goal(task="pour", liquid="honey", target_mass_g=20.0)


def test_the_cli_refuses_an_unknown_liquid_without_a_traceback():
    out = subprocess.run([sys.executable, "-c", "import sys; from labconsole.cli import main; sys.exit(main())", "run", "--task", "pour", "--liquid", "honey", "--mass", "20", "--headless", "--json"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "known liquids: water, sucrose_50, olive_oil" in out.stderr and "Traceback" not in out.stderr


def test_the_trial_pours_the_liquid_the_goal_names():
    from labconsole.session import RunSpec, Session, open_lab, run_trial

    session = Session(open_lab())
    try:
        r = run_trial(session, RunSpec(goal=Goal(task="pour", liquid="olive_oil", target_mass_g=10.0), method="inner", seed=1, camera_events=False))
        assert session.lab.truth()["vessels"]["beaker"]["liquid"] == "olive_oil"
        assert "olive_oil" in r.report
    finally:
        session.close()
