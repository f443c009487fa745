"""``labconsole skills``: every LabSkill action with its level, description and JSON schema."""

from __future__ import annotations

import argparse
import json
from typing import Any

LEVELS = ("atomic", "tool", "semantic")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("skills", help="list the LabSkill actions (atomic, tool, semantic) with their schemas", description="List every action the agent can take, as a model sees it: name, level, one-line description and JSON schema of its arguments. An action on the wire is {\"action\": NAME, \"args\": {...}}.")
    p.add_argument("--level", choices=LEVELS, default=None, help="only this level")
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.add_argument("--tools", action="store_true", help="print OpenAI-style tool definitions (what the LLM policy sends)")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    from agents.skills.labskill import catalogue_listing, tool_definitions

    skills = [s for s in catalogue_listing() if args.level is None or s["level"] == args.level]
    if args.tools:
        print(json.dumps(tool_definitions([s["name"] for s in skills]), indent=2))
        return 0
    if args.json:
        print(json.dumps(skills, indent=2))
        return 0
    width = max(len(s["name"]) for s in skills)
    for level in LEVELS:
        group = [s for s in skills if s["level"] == level]
        if not group:
            continue
        print(f"{level}:")
        for s in group:
            props = s["schema"].get("properties", {})
            req = set(s["schema"].get("required", []))
            sig = ", ".join(f"{k}{'' if k in req else '?'}" for k in props)
            print(f"  {s['name'].ljust(width)}  ({sig})  {s['description']}")
    return 0
