"""Exploration without regret: a scratch copy of the bank the console's trials learn in instead.

``labconsole run --scratch`` copies the bank (its ``.duckdb`` and ``.wal``) into the data
folder's ``scratch/`` and runs every trial of the session on the copy. When the console closes,
the person sees what the session would change in the real bank (the copy's events since it was
taken) and chooses: merge it (the copy replaces the bank, only if nothing else wrote the bank
meanwhile), drop it, or keep the copy's file to look at later.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from labconsole.bank_changes import OPS


class ScratchError(Exception):
    """The scratch bank cannot be merged or made (the message says why and what to do)."""


def _stamp(path: Path) -> tuple[tuple[int, int], ...]:
    """What says a bank file changed: size and mtime of the ``.duckdb`` and its ``.wal``."""
    out = []
    for p in (path, Path(str(path) + ".wal")):
        st = p.stat() if p.exists() else None
        out.append((st.st_size, st.st_mtime_ns) if st else (-1, -1))
    return tuple(out)


def _copy_bank(src: Path, dst: Path) -> None:
    shutil.copy2(src, dst)
    wal = Path(str(src) + ".wal")
    if wal.exists():
        shutil.copy2(wal, str(dst) + ".wal")


@dataclass(frozen=True)
class ScratchSummary:
    """What merging the scratch bank would change in the real one."""

    trials: int
    counts: dict[str, int]
    added: list[str] = field(default_factory=list)  # texts of the records that would be new

    def text(self) -> str:
        if not self.trials and not self.counts:
            return "nothing: no trial changed the scratch bank"
        ops = ", ".join(f"{n} {op}" for op, n in self.counts.items()) or "no experience change"
        return f"{self.trials} trial{'' if self.trials == 1 else 's'} recorded; experience: {ops}"


@dataclass
class ScratchBank:
    """A copy of ``original`` at ``path`` (``base_event``: the original's last event id then)."""

    original: Path
    path: Path
    base_event: int
    base_trials: int
    original_stamp: tuple[tuple[int, int], ...]

    @classmethod
    def start(cls, original: str | Path, folder: str | Path) -> "ScratchBank":
        """Copy ``original`` (a bank file, or a path where none exists yet) into ``folder``."""
        from memory.readonly import query_file

        original, folder = Path(original), Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{original.stem}-scratch-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.duckdb"
        base_event = base_trials = 0
        if original.exists():
            _copy_bank(original, path)
            _, rows = query_file(path, "SELECT (SELECT coalesce(max(event_id), 0) FROM experience_events), (SELECT count(*) FROM trials)")
            base_event, base_trials = int(rows[0][0]), int(rows[0][1])
        return cls(original, path, base_event, base_trials, _stamp(original))

    def summary(self) -> ScratchSummary:
        """What the session did to the copy (read from a private copy: the lab may hold it)."""
        from memory.readonly import private_copy, query_file

        if not self.path.exists():
            return ScratchSummary(0, {})
        with private_copy(self.path) as copy:
            _, trials = query_file(copy, "SELECT count(*) FROM trials")
            _, ops = query_file(copy, "SELECT op, count(*) FROM experience_events WHERE event_id > ? GROUP BY op", [self.base_event])
            _, added = query_file(copy, "SELECT e.text FROM experience_events v JOIN experiences e ON e.id = v.experience_id "
                                        "WHERE v.event_id > ? AND v.op = 'ADD' ORDER BY v.event_id", [self.base_event])
        counts = {op: n for op, n in sorted(ops, key=lambda r: OPS.index(r[0]) if r[0] in OPS else len(OPS))}
        return ScratchSummary(int(trials[0][0]) - self.base_trials, counts, [str(r[0]) for r in added])

    def merge(self) -> Path:
        """Make the copy the bank (the copy must be closed). Refused, and the copy kept, when
        something else changed the bank since the copy was taken."""
        if _stamp(self.original) != self.original_stamp:
            raise ScratchError(f"{self.original} changed since the scratch copy was taken: not merged, so nothing is lost; "
                               f"the session's bank is kept at {self.path}")
        self.original.parent.mkdir(parents=True, exist_ok=True)
        wal = Path(str(self.path) + ".wal")
        os.replace(self.path, self.original)
        target_wal = Path(str(self.original) + ".wal")
        if wal.exists():
            os.replace(wal, target_wal)
        elif target_wal.exists():
            target_wal.unlink()  # the copy's .duckdb is complete; an old .wal would replay on top of it
        return self.original

    def drop(self) -> None:
        """Delete the copy (the bank was never touched)."""
        for p in (self.path, Path(str(self.path) + ".wal")):
            if p.exists():
                p.unlink()
