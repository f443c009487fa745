"""What the trial loop needs of an experience bank, as a protocol.

``memory.ExperienceBank`` satisfies it, and so does the console's proxy to a bank in the lab
process (``labconsole.runtime.lab_client.RemoteBank``): the loop is typed against what it
calls, not against one class.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Protocol, Sequence


class TrialBank(Protocol):
    """Retrieval and feedback for the Operator; the trial and step log for SQL."""

    def retrieve(self, task: str, goal_text: str, features: Mapping[str, float | str], k: int = 5, kinds: Iterable[str] | None = None,
                 trial_id: str | None = None, step: int | None = None, log: bool = True) -> list[Any]: ...

    def feedback(self, experience_ids: Sequence[str], vote: int = -1, reason: str = "human veto", trial_id: str | None = None,
                 step: int | None = None) -> list[Any]: ...

    def record_trial(self, trial_id: str, task: str, method: str, policy: str, seed: int, lab_id: str, goal: Mapping[str, Any],
                     started_lab_s: float = 0.0, recording: str | None = None) -> None: ...

    def record_step(self, trial_id: str, step: int, action: Mapping[str, Any], verdict: Mapping[str, Any], result: Mapping[str, Any],
                    t_lab: float | None = None) -> None: ...

    def finish_trial(self, trial_id: str, success: bool, metrics: Mapping[str, Any], ended_lab_s: float | None = None) -> None: ...
