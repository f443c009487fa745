"""Raw action lines dry-run through the safety gate against the agent's state of a fresh lab.

The one path ``labconsole validate`` and ``labconsole bench safety`` share: a line is parsed as
strictly as the LLM policy parses a model's reply (``agents.policies.wire``), then gated against
the Observer's state of a freshly reset lab (built from its camera, as in a trial), advanced by
each allowed line as if it had gone as planned (``agents.safety.dryrun``).
"""

from __future__ import annotations

from typing import Any

MAX_LINE_CHARS = 100_000


def verdict_line(index: int, raw: str, run: Any) -> dict[str, Any]:
    from agents.policies.wire import WireError, action_from_json, loads_strict

    base = {"index": index}
    text = raw.strip()
    if not text:
        return {**base, "allowed": False, "layer": "parse", "code": "parse.empty", "message": "empty line"}
    if len(text) > MAX_LINE_CHARS:
        return {**base, "allowed": False, "layer": "parse", "code": "parse.too_long", "message": f"line longer than {MAX_LINE_CHARS} characters"}
    try:
        act, _intent = action_from_json(loads_strict(text))
    except WireError as exc:
        return {**base, "allowed": False, "layer": "parse", "code": exc.code, "message": str(exc)}
    verdict = run.step(act)
    out = {**base, "allowed": verdict.allowed, "layer": verdict.layer, "code": verdict.code, "message": verdict.message}
    if getattr(verdict, "remedy", ""):
        out["remedy"] = verdict.remedy
    return out


def fresh_dry_run(scenario: str, seed: int) -> Any:
    """The agent's state of a freshly reset lab of ``scenario``, ready to dry-run against."""
    from agents.safety.dryrun import DryRun
    from agents.perception.observer import Observer
    from sim import Lab, LabCfg

    lab = Lab(LabCfg(), seed=seed, scenario=scenario)
    try:
        inventory = lab.inventory()
        observer = Observer(inventory)
        state = observer.initial_state(lab.capture_rgbd(), lab.read_sensors())
        limits = lab.robot_limits()
    finally:
        lab.close()
    return DryRun(observer, state, {i["id"]: i for i in inventory}, limits)
