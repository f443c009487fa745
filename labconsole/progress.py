"""Progress of a headless trial on stderr: one line per proposal, block and measurement."""

from __future__ import annotations

import sys
from typing import Any, TextIO


class StderrProgress:
    """An event-stream subscriber that keeps the user informed without touching stdout."""

    def __init__(self, stream: TextIO | None = None):
        self.out = stream or sys.stderr

    def __call__(self, event: dict[str, Any]) -> None:
        t, data = event["type"], event["data"]
        prefix = f"[{event['t_lab']:8.1f} s] step {event['step']:3d} "
        if t == "trial.start":
            print(f"trial {data['trial_id']}: {data['goal_text']} ({data['method']}, {data['policy']}, seed {data['seed']})", file=self.out)
        elif t == "proposal":
            print(prefix + data["intent"], file=self.out)
        elif t == "gate" and not data["allowed"]:
            print(prefix + f"  BLOCKED {data['code']}: {data['message']}", file=self.out)
        elif t == "dispatch" and not data["ok"]:
            print(prefix + f"  FAULT {data.get('fault')}: {data.get('message')}", file=self.out)
        elif t == "dispatch" and data["action"].get("action") == "measure":
            fb = data["feedback"]
            print(prefix + f"  pH {fb.get('ph')}  EC {fb.get('ec_us_cm')} uS/cm", file=self.out)
        elif t == "trial.end":
            print(f"trial {data['trial_id']}: {'SUCCESS' if data['success'] else 'not reached'}, {data['additions']} additions, {data['gate_intercepts']} gate intercepts, {data['lab_time_s']} s lab time", file=self.out)
        self.out.flush()
