"""The agent's loop configurations: the bottom layer that every run configuration extends.

``RunConfig`` is what every world's loop needs (which method acts, from which seed, for how many
steps): the lab's ``TrialConfig`` extends it, and so does the household episodes' stream
(``labconsole.experiments.alfworld.StreamConfig``). ``labconsole.session.RunSpec`` extends
``TrialConfig`` with the wiring (policy, bank file, recording); the continual runs and fleets
extend that in turn. Kept apart from ``trial.py`` so a spec can be built (CLI parsing, the lab
process's start message) without loading the trial machinery.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.goals import Goal


@dataclass(kw_only=True)
class RunConfig:
    """Who acts, from which seed, for how many steps."""

    #: The method's name (the lab's ``agents.methods.METHODS``: act, react, inner, labevolver,
    #: adaptive_pd; the household's ``agents.household.methods.METHODS``).
    method: str = "labevolver"
    seed: int = 0
    #: Operator steps before the loop gives up.
    max_steps: int = 120


@dataclass(kw_only=True)
class TrialConfig(RunConfig):
    """One trial of the lab's inner loop."""

    goal: Goal
    lab_id: str = "lab-1"
    #: The lab's hidden profile id, as the lab reports it (for the records; the agent cannot read the profile).
    lab_profile_id: str = ""
    retrieve_k: int = 5
    camera_events: bool = True
    #: None: a new id (``task-sSEED-xxxxxx``) when the trial starts.
    trial_id: str | None = None
    fiducials: bool = False  # the Observer also decodes ArUco tags on labware
    supervisor_every: int = 6  # Supervisor checkpoint period, dispatched steps
