"""What the parts of the trial loop need of their collaborators, as protocols.

``TrialBank`` is what the loop needs of an experience bank: ``memory.ExperienceBank`` satisfies
it, and so does the console's proxy to a bank in the lab process
(``labconsole.runtime.lab_client.RemoteBank``). ``StepHost`` is what the approval step
(``decide``) and the dispatcher need of the trial runner that calls them, so they are typed
against what they use and import nothing of ``trial.py`` (which imports them).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Protocol, Sequence

if TYPE_CHECKING:
    from agents.lab_interface import LabInterface
    from agents.loop.assistance import Assistant
    from agents.loop.trajectory import Trajectory
    from agents.policies.operator import Proposal
    from agents.safety.approval import Approver
    from agents.safety.gate import GateVerdict
    from agents.skills.toolbox import ToolBox
    from agents.state import LabState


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


class StepHost(Protocol):
    """The trial runner as the approval step and the dispatcher see it."""

    lab: LabInterface
    approver: Approver
    assistant: Assistant
    control: Any  # agents.loop.trial.TrialControl: stop, pause, resume events
    state: LabState
    trajectory: Trajectory
    toolbox: ToolBox
    step_no: int

    def emit(self, type_: str, data: dict[str, Any]) -> None: ...

    def gate(self, act: Any, state: LabState) -> GateVerdict: ...

    def downvote(self, proposal: Proposal, reason: str) -> None: ...

    def record_step(self, act: Any, result: dict[str, Any], verdict: dict[str, Any] | None = None) -> None: ...

    def camera(self, frame: Any) -> None: ...

    def sensor(self, readings: Any) -> None: ...


#: A subscriber to a trial's event stream.
Subscriber = Callable[[dict[str, Any]], None]
