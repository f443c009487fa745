"""What a trial changed in the experience bank, said in a few words, and undone on request.

Every change the bank makes is an event (ADD, UPDATE, UPVOTE, DOWNVOTE, DECAY, DELETE) that
keeps the trial it came from; ``ExperienceBank.rollback`` restores a record to its state just
before one event. Undoing a trial rolls back its events newest first, so every record it
touched is as it was before the trial (the trials row and its steps stay: the log is history).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: Order the summary names the operations in.
OPS = ("ADD", "UPDATE", "UPVOTE", "DOWNVOTE", "DECAY", "DELETE")


@dataclass(frozen=True)
class BankEvent:
    """One change a trial made (not rolled back yet)."""

    event_id: int
    op: str
    experience_id: str
    delta: float
    reason: str


@dataclass(frozen=True)
class TrialChanges:
    """The changes one trial made to the bank that are still in force, newest first."""

    trial_id: str
    events: tuple[BankEvent, ...]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for e in self.events:
            out[e.op] = out.get(e.op, 0) + 1
        return {op: out[op] for op in OPS if op in out}

    def summary(self) -> str:
        """``1 ADD, 6 DOWNVOTE, 8 DECAY`` (or ``no change``)."""
        counts = self.counts()
        return ", ".join(f"{n} {op}" for op, n in counts.items()) if counts else "no change"


def trial_changes(bank: Any, trial_id: str) -> TrialChanges:
    """The events of ``trial_id`` in ``bank`` that no ROLLBACK has undone, newest first (read-only SQL)."""
    _, rows = bank.sql(
        "SELECT event_id, op, experience_id, delta, reason FROM experience_events "
        "WHERE trial_id = ? AND op <> 'ROLLBACK' AND event_id NOT IN "
        "(SELECT undoes FROM experience_events WHERE op = 'ROLLBACK' AND undoes IS NOT NULL) ORDER BY event_id DESC",
        [trial_id])
    return TrialChanges(trial_id, tuple(BankEvent(int(r[0]), str(r[1]), str(r[2]), float(r[3]), str(r[4] or "")) for r in rows))


def undo_trial(bank: Any, trial_id: str) -> TrialChanges:
    """Roll back every change ``trial_id`` made that is still in force, newest first; returns
    what was undone. A rollback that fails (BankError) stops there, and says which event."""
    changes = trial_changes(bank, trial_id)
    for event in changes.events:
        bank.rollback(event.event_id)
    return changes
