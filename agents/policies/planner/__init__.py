"""The offline planner policy, one module per part of what it does.

- ``policy``: ``PlannerPolicy``, the method switch (act, react, inner, labevolver), recovery
  from exceptions and Act's one-shot plan;
- ``titration``: measure, dose from the sample model, re-measure (ph, phec);
- ``react``: ReAct's steps on the raw readings alone;
- ``pour``: a target mass of a liquid with PD gains;
- ``experience``: what the planner takes from retrieved experience (labevolver).
"""

from agents.policies.planner.policy import PlannerPolicy

__all__ = ["PlannerPolicy"]
