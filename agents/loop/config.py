"""The trial loop's configuration: the bottom layer that every run configuration extends.

``labconsole.session.RunSpec`` extends it with the policy, the bank file and the recording;
the continual runs and fleets extend that in turn. Kept apart from ``trial.py`` so a spec can be
built (CLI parsing, the lab process's start message) without loading the trial machinery.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.goals import Goal


@dataclass(kw_only=True)
class TrialConfig:
    """One trial of the inner loop."""

    goal: Goal
    #: The method's name (``agents.methods.METHODS``: act, react, inner, labevolver, adaptive_pd).
    method: str = "labevolver"
    seed: int = 0
    lab_id: str = "lab-1"
    #: The lab's hidden profile id, as the lab reports it (for the records; the agent cannot read the profile).
    lab_profile_id: str = ""
    max_steps: int = 120
    retrieve_k: int = 5
    camera_events: bool = True
    #: None: a new id (``task-sSEED-xxxxxx``) when the trial starts.
    trial_id: str | None = None
    fiducials: bool = False  # the Observer also decodes ArUco tags on labware
    supervisor_every: int = 6  # Supervisor checkpoint period, dispatched steps
