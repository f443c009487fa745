"""Operator policies: ``planner`` (offline, deterministic) and ``llm`` (OpenAI-compatible)."""

from __future__ import annotations

from typing import Any


def make_policy(name: str, **options: Any):
    """Build a policy by name (``planner`` or ``llm``)."""
    if name == "planner":
        from agents.policies.planner import PlannerPolicy

        return PlannerPolicy()
    if name == "llm":
        from agents.policies.llm import LLMPolicy

        return LLMPolicy(**options)
    raise ValueError(f"unknown policy {name!r}; use 'planner' or 'llm'")
