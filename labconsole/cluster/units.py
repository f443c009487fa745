"""Units of work for the executor: a stream of rows, or one independent trial.

The executor knows no experiment: what a unit does is its own (the continual stream of the
experiments is ``labconsole.experiments.streams.StreamUnit``).

A unit is any picklable object with a ``key`` (unique within a run; it names the unit's work
folder), a ``total`` (rows it will yield, for the progress bar) and ``run(workdir)``, which
yields ``(index, row)`` pairs as its work commits. ``row`` is a JSON-serialisable dict.

A unit may be run more than once (a worker lost mid-stream is retried). On a retry ``run`` is
called again with the same ``workdir`` and must resume from what it committed there; it may
yield rows it had already committed again, with the same index: the executor reports each
``(key, index)`` once. A unit that yields an index it never committed before a crash gets the
row of the retry, so a unit yields a row only once its effects are committed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol, runtime_checkable

Row = dict[str, Any]


@runtime_checkable
class Unit(Protocol):
    """What the executor runs."""

    key: str

    @property
    def total(self) -> int:
        """Rows the unit yields when it completes."""
        ...

    def run(self, workdir: Path) -> Iterator[tuple[int, Row]]:
        """Do the work (resuming from ``workdir``), yielding each row once it is committed."""
        ...


@dataclass
class TrialUnit:
    """One independent piece of work (a trial, an episode): ``fn(*args)`` returns its row.

    Nothing to resume: a retry calls ``fn`` again, so ``fn`` must give the same row for the
    same arguments (seeded), and must be importable on the workers (a module-level function).
    """

    key: str
    fn: Callable[..., Row]
    args: tuple[Any, ...] = ()
    index: int = 0

    @property
    def total(self) -> int:
        return 1

    def run(self, workdir: Path) -> Iterator[tuple[int, Row]]:
        yield self.index, self.fn(*self.args)


@dataclass
class FnStreamUnit:
    """A stream of rows from ``fn(workdir, *args)``, a generator of ``(index, row)`` pairs.

    For streams other than the pH continual run (e.g. ALFWorld task streams): ``fn`` owns its
    resume, from what it committed under ``workdir``, and yields a row only once committed.
    """

    key: str
    fn: Callable[..., Iterator[tuple[int, Row]]]
    n_rows: int
    args: tuple[Any, ...] = ()

    @property
    def total(self) -> int:
        return self.n_rows

    def run(self, workdir: Path) -> Iterator[tuple[int, Row]]:
        yield from self.fn(workdir, *self.args)
