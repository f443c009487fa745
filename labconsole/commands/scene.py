"""``labconsole scene``: what is on the bench of a scenario (object ids from the inventory sheet).

With ``--observe`` the bench is also rendered and looked at by the agent's Observer: each
object's detected grasp point and confidence beside the simulator's truth, the quickest check
that the labware catalogue still matches the scene after the scene changed. With ``--variant``
the bench is set up with lab conditions (``sim.variants``), and what differs from the plain
bench is listed: sheet entries added, removed or changed, labware that stands elsewhere, and
what only a pour or a reading would show (a liquid's flow, a bottle's strength, an untared
balance).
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
    from labconsole.arguments import lab_variants
    from sim.variants import VARIANTS

    p.add_argument("--variant", type=lab_variants, default=(), metavar="NAME[,NAME...]",
                   help=f"set the bench up with lab conditions and list what differs from the plain bench ({', '.join(VARIANTS)})")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    import sys

    from sim import Lab, LabCfg
    from sim.variants import apply_variants

    try:
        lab = Lab(apply_variants(args.variant, LabCfg(camera=args.observe)), seed=args.seed, scenario=args.scenario)
    except ValueError as exc:
        print(f"labconsole scene: {exc}", file=sys.stderr)
        return 2
    try:
        inventory = lab.inventory()
        out: dict[str, Any] = {"scenario": args.scenario, "objects": [i["id"] for i in inventory], "inventory": inventory}
        if args.variant:
            out["variants"] = list(args.variant)
            out["differs"] = differences(lab, args.seed, args.scenario)
        if args.observe:
            out["observed"] = _observe(lab, inventory)
    finally:
        lab.close()
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    if args.variant:
        from sim.variants import CATALOGUE

        print(f"lab variants {', '.join(args.variant)}: " + "; ".join(CATALOGUE[v].summary for v in args.variant))
        print("what differs from the plain bench:")
        for line in out["differs"] or ["nothing this scenario shows (see the variant's task)"]:
            print(f"  {line}")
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


def differences(lab: Lab, seed: int, scenario: str) -> list[str]:
    """What the variant bench ``lab`` has that the plain bench of the same lab does not: sheet
    entries added, removed, changed; labware standing elsewhere; what only a pour or a reading
    shows (flow, a bottle's strength, the balance's reading). For a person: the simulator's
    truth is read here, never by the agent."""
    import numpy as np

    from sim import Lab, LabCfg

    plain = Lab(LabCfg(lab_id=lab.cfg.lab_id, profile_seed=lab.cfg.profile_seed, camera=False), seed=seed, scenario=scenario)
    try:
        a, b = {i["id"]: i for i in plain.inventory()}, {i["id"]: i for i in lab.inventory()}
        lines = [f"+ {k} ({b[k]['kind']})" + (f": {_brief(b[k])}" if _brief(b[k]) else "") for k in b if k not in a]
        lines += [f"- {k}" for k in a if k not in b]
        for k in (k for k in b if k in a):
            changed = {f: (a[k].get(f), b[k].get(f)) for f in sorted(set(a[k]) | set(b[k])) if a[k].get(f) != b[k].get(f)}
            lines += [f"~ {k}: {f} {old} -> {new}" for f, (old, new) in changed.items()]
        for k in (k for k in b if k in a and plain.is_object(k) and lab.is_object(k)):
            p, q = plain.body_pos(k)[:2], lab.body_pos(k)[:2]
            if float(np.linalg.norm(p - q)) > 0.005:
                lines.append(f"~ {k} stands at ({q[0]:.2f}, {q[1]:.2f}) m, not ({p[0]:.2f}, {p[1]:.2f})")
        lines += _hidden(plain, lab)
        return lines
    finally:
        plain.close()


def _brief(item: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in item.items() if k not in ("id", "kind") and v is not None)


def _hidden(plain: Lab, lab: Lab) -> list[str]:
    """What the sheet does not say and a pour or a reading would show."""
    out = []
    for reagent, d in lab.dispensers.items():
        base = plain.dispensers.get(reagent)
        if base is not None and abs(d.molar - base.molar) > 1e-9:
            out.append(f"~ the {reagent} bottle is {d.molar:.4f} M (the plain bench's: {base.molar:.4f} M); its label says the same as before")
    for name, flow in getattr(lab, "flow_overrides", {}).items():
        out.append(f"~ the {name} in the source beaker flows at {flow.viscosity_mpa_s:.1f} mPa s (its label's liquid: {plain.liquid_of(plain.vessels['source_beaker']).viscosity_mpa_s:.1f})"
                   if "source_beaker" in plain.vessels else f"~ {name} flows at {flow.viscosity_mpa_s:.1f} mPa s")
    shown, zero = lab.read_sensors().balance_g, plain.read_sensors().balance_g
    if shown is not None and zero is not None and abs(shown - zero) > 0.05:
        out.append(f"~ the balance reads {shown:.2f} g at the start (tared: {zero:.2f} g)")
    return out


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
