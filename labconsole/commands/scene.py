"""``labconsole scene``: what is on the bench of a scenario (object ids from the inventory sheet).

With ``--observe`` the bench is also rendered and looked at by the agent's Observer: each
object's detected grasp point and confidence beside the simulator's truth, the quickest check
that the labware catalogue still matches the scene after the scene changed.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim import Lab


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("scene", help="list the object ids of a scenario (and what the Observer sees of them)", description="List the labware of a scenario from the lab's inventory sheet: ids, kinds, capacities, reagents. --observe adds the Observer's detections from a rendered frame.")
    p.add_argument("--scenario", default="ph", help="ph, phec, pour or pour:LIQUID (default ph)")
    p.add_argument("--seed", type=int, default=1, help="seed of the reset (default 1)")
    p.add_argument("--observe", action="store_true", help="render the bench and add the Observer's detections (pose error vs truth, confidence)")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    import sys

    from sim import Lab, LabCfg

    try:
        lab = Lab(LabCfg(camera=args.observe), seed=args.seed, scenario=args.scenario)
    except ValueError as exc:
        print(f"labconsole scene: {exc}", file=sys.stderr)
        return 2
    try:
        inventory = lab.inventory()
        out: dict[str, Any] = {"scenario": args.scenario, "objects": [i["id"] for i in inventory], "inventory": inventory}
        if args.observe:
            out["observed"] = _observe(lab, inventory)
    finally:
        lab.close()
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    print(f"scenario {args.scenario}: {len(inventory)} objects")
    seen = {o["id"]: o for o in out.get("observed", [])}
    for item in inventory:
        extra = ", ".join(f"{k} {v}" for k, v in item.items() if k not in ("id", "kind") and v is not None)
        line = f"  {item['id']:<16} {item['kind']:<10} {extra}"
        if item["id"] in seen:
            o = seen[item["id"]]
            line += f"  | seen, confidence {o['confidence']:.2f}" + (f", {o['error_mm']:.1f} mm from truth" if o.get("error_mm") is not None else "")
        elif args.observe:
            line += "  | not seen"
        print(line)
    return 0


def _observe(lab: Lab, inventory: list[dict[str, Any]]) -> list[dict[str, Any]]:
    import numpy as np

    from agents.perception.catalogue import catalogue_for
    from agents.perception.detect import detect

    f = lab.capture_rgbd()
    out = []
    for d in detect(f.rgb, f.depth_m, f.fx, f.fy, f.cx, f.cy, f.camera_to_base, catalogue_for(inventory)):
        entry: dict[str, Any] = {"id": d.id, "confidence": d.confidence, "grasp_point": np.round(d.grasp_point, 4).tolist(), "source": d.source}
        try:
            truth = lab.data.site(f"{d.id}_grasp").xpos
            entry["error_mm"] = round(float(np.linalg.norm(d.grasp_point - truth)) * 1000.0, 2)
        except KeyError:
            entry["error_mm"] = None  # stations and the rinse cup have no grasp site
        out.append(entry)
    return out
