"""Where the console keeps what it makes: the data folder, its default bank and its recordings.

``$XDG_DATA_HOME/labconsole``, else ``~/.local/share/labconsole`` (the XDG base-directory
default): ``bank.duckdb`` for bare ``labconsole``'s experience, ``recordings/`` for every
console trial that was not told to record elsewhere (``--record``) or not at all (``--no-record``).
"""

from __future__ import annotations

import os
from pathlib import Path


def data_folder() -> Path:
    """The console's data folder (not created here)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "labconsole"


def default_bank_path() -> Path:
    """Where bare ``labconsole`` keeps its experience bank: ``<data folder>/bank.duckdb``."""
    return data_folder() / "bank.duckdb"


def default_recordings_folder() -> Path:
    """Where the console records its trials unless told otherwise: ``<data folder>/recordings``."""
    return data_folder() / "recordings"


def recent_recordings(folders: list[Path | str], limit: int = 10) -> list[Path]:
    """The newest ``.mcap`` files in ``folders`` (a ``.mcap`` path stands for its folder), newest first."""
    seen: dict[Path, float] = {}
    for folder in folders:
        f = Path(folder).expanduser()
        f = f.parent if f.suffix == ".mcap" else f
        if not f.is_dir():
            continue
        for p in f.glob("*.mcap"):
            try:
                seen[p.resolve()] = p.stat().st_mtime
            except OSError:
                continue  # gone meanwhile
    return sorted(seen, key=lambda p: seen[p], reverse=True)[:limit]
