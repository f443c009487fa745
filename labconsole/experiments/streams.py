"""A continual stream that survives losing its worker: bank checkpoints beside a stream log.

A stream's work folder holds:

- ``rows.jsonl``: one curve row per finished trial (the stream log);
- ``bank-NNNNN.duckdb`` (and its ``.wal``): a copy of the stream's bank taken right after trial
  NNNNN, while the bank is idle;
- ``committed.json``: which trial is committed and which copy holds its bank. It is replaced
  atomically (write, then rename) after the copy and the row are on disk: that rename is the
  trial's commit.
- ``bank.duckdb``: the working bank, restored from the last copy at every (re)start.

So a stream killed anywhere resumes after its last committed trial: the bank is the one that
trial left, log lines past the commit are dropped, and the lab is advanced to that trial (its
drift events replayed, since the hidden profile's drift is a function of the trial number).
Rows of a resumed stream are the rows of an uninterrupted one (wall times aside).
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

from labconsole.cluster.units import Row
from labconsole.experiments.continual import EvolveConfig, iter_evolution, open_bank, open_lab

if TYPE_CHECKING:
    from memory import ExperienceBank


@dataclass
class StreamUnit:
    """One continual stream: ``config.trials`` trials of one lab, its bank carried over.

    Its bank lives in ``workdir`` (the stream log, above): after every trial the bank is
    checkpointed with the trial's row, so a retried stream resumes after its last committed
    trial. The row is ``TrialRow.to_dict()``; the index is the trial number.
    """

    key: str
    config: EvolveConfig
    #: Extra fields copied into every row (e.g. the method and seed of a sweep).
    tags: dict[str, Any] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return int(self.config.trials)

    def run(self, workdir: Path) -> Iterator[tuple[int, Row]]:
        for n, row in run_stream(self.config, workdir):
            yield n, {**row, **self.tags}


MARKER = "committed.json"
ROWS = "rows.jsonl"
WORK_BANK = "bank.duckdb"


def committed(workdir: Path) -> tuple[list[dict[str, Any]], Path | None]:
    """The committed rows of the stream in ``workdir`` and the bank copy they left (or None)."""
    marker = Path(workdir) / MARKER
    if not marker.exists():
        return [], None
    meta = json.loads(marker.read_text())
    k = int(meta["trials"])
    lines = (Path(workdir) / ROWS).read_text().splitlines()[:k]
    return [json.loads(line) for line in lines], Path(workdir) / meta["bank"]


def final_bank(workdir: Path) -> Path | None:
    """The bank copy of the last committed trial (what the stream's bank holds at its end)."""
    return committed(workdir)[1]


def run_stream(cfg: EvolveConfig, workdir: Path) -> Iterator[tuple[int, dict[str, Any]]]:
    """Run (or resume) the stream ``cfg`` in ``workdir``; yields ``(trial, row)`` once committed.

    Rows already committed by an earlier attempt are yielded first (the executor reports each
    trial once). The stream's bank lives in ``workdir``; an existing ``cfg.memory`` is its starting bank.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    rows, ckpt = committed(workdir)
    for row in rows:
        yield int(row["trial"]), row
    k = len(rows)
    # Lines past the commit belong to a trial that never committed.
    _keep_lines(workdir / ROWS, k)
    if cfg.stream:
        _keep_stream(Path(cfg.stream), cfg.first_trial + k)
    if k >= cfg.trials:
        return
    bank_path = workdir / WORK_BANK
    for p in (bank_path, Path(str(bank_path) + ".wal")):
        p.unlink(missing_ok=True)
    if ckpt is not None:
        shutil.copyfile(ckpt, bank_path)
        if Path(str(ckpt) + ".wal").exists():
            shutil.copyfile(str(ckpt) + ".wal", str(bank_path) + ".wal")
    elif cfg.memory and cfg.memory != ":memory:" and Path(cfg.memory).exists():
        shutil.copyfile(cfg.memory, bank_path)  # the stream goes on from a bank it was given
    run_cfg = replace(cfg, first_trial=cfg.first_trial + k, trials=cfg.trials - k, memory=str(bank_path))
    lab, _ = open_lab(run_cfg)
    bank = open_bank(run_cfg)
    try:
        if k and cfg.new_bottle_every:
            lab.profile.new_bottle_every = cfg.new_bottle_every
            n = run_cfg.first_trial - 1
            lab.start_trial(n) if hasattr(lab, "start_trial") else lab.profile.on_trial(n)
        for row in iter_evolution(run_cfg, lab=lab, bank=bank):
            k += 1
            d = row.to_dict()
            _commit(bank, workdir, d, k)
            yield int(d["trial"]), d
        # The stream is done: closing the bank folds its log into the file; the last copy
        # becomes that one file (what gather and --memory get).
        bank.close()
        _, last = committed(workdir)
        if last is not None:
            shutil.copyfile(bank_path, str(last) + ".tmp")
            os.replace(str(last) + ".tmp", last)
            Path(str(last) + ".wal").unlink(missing_ok=True)
    finally:
        bank.close()
        lab.close()


def _commit(bank: ExperienceBank, workdir: Path, row: dict[str, Any], k: int) -> None:
    n = int(row["trial"])
    copy = workdir / f"bank-{n:05d}.duckdb"
    for p in (copy, Path(str(copy) + ".wal")):
        p.unlink(missing_ok=True)  # left by an attempt that died before committing trial n
    # The bank is idle here (its trial ended and flushed): the file and its write-ahead log hold
    # every committed change, so a plain copy of both is a consistent bank (DuckDB replays the
    # log on open). ~100x cheaper than ExperienceBank.snapshot, which rewrites every table.
    work = Path(bank.path)
    shutil.copyfile(work, copy)
    if Path(str(work) + ".wal").exists():
        shutil.copyfile(str(work) + ".wal", str(copy) + ".wal")
    with open(workdir / ROWS, "a") as f:
        f.write(json.dumps(row, default=str) + "\n")
        f.flush()
        os.fsync(f.fileno())
    marker, tmp = workdir / MARKER, workdir / (MARKER + ".tmp")
    old = json.loads(marker.read_text())["bank"] if marker.exists() else None
    tmp.write_text(json.dumps({"trials": k, "trial": n, "bank": copy.name}))
    os.replace(tmp, marker)
    if old and old != copy.name:
        (workdir / old).unlink(missing_ok=True)
        (workdir / (old + ".wal")).unlink(missing_ok=True)


def _keep_lines(path: Path, k: int) -> None:
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    if len(lines) > k:
        path.write_text("".join(lines[:k]))


def _keep_stream(path: Path, first_uncommitted: int) -> None:
    """Drop experience-stream lines (``EvolveConfig.stream``) of trials not committed."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = [line for line in lines if line.strip() and json.loads(line).get("trial", 0) < first_uncommitted]
    if len(kept) != len(lines):
        path.write_text("".join(kept))
