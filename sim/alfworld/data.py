"""Where the ALFWorld game files are: find, verify and unpack them outside the repository.

The games ship as one archive with a ``SHA256SUMS`` file (``../shared/alfworld`` beside a clone,
or wherever ``alfworld-download`` put them). `ensure_data` verifies the archive, unpacks it once
under the user's cache folder and returns the folder that holds ``json_2.1.1``; `data_root` only
looks. ``ALFWORLD_DATA`` (the variable the alfworld package itself reads) overrides both.
"""

from __future__ import annotations

import hashlib
import os
import tarfile
from pathlib import Path

ENV_DATA = "ALFWORLD_DATA"
ARCHIVE = "alfworld_tw-pddl_v0.4_move-verbs_4027games.tar.xz"
SPLITS = ("train", "valid_seen", "valid_unseen", "valid_train")
GAME_FILE = "game.tw-pddl"


class AlfworldDataError(Exception):
    """The game files are missing or damaged; the message says how to get them."""


def cache_dir() -> Path:
    """Unpack target: ``$XDG_CACHE_HOME/labevolver/alfworld`` (default ``~/.cache/...``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "labevolver" / "alfworld"


def shared_archive_dirs(repo_root: Path | None = None) -> list[Path]:
    """Folders that may hold the archive: ``../shared/alfworld`` beside the repository."""
    root = repo_root or Path(__file__).resolve().parents[2]
    return [root.parent / "shared" / "alfworld", root / "shared" / "alfworld"]


def _has_games(folder: Path) -> bool:
    return (folder / "json_2.1.1").is_dir()


#: What the alfworld package sets ALFWORLD_DATA to, on import, when nobody set it
#: (alfworld/info.py: "in case it wasn't").
PACKAGE_DEFAULT = Path("~/.cache/alfworld").expanduser()


def chosen_data() -> Path | None:
    """The folder ALFWORLD_DATA names, when a person chose it: None when it is unset, or is the
    alfworld package's own default without games (set by importing alfworld; taking it for a
    choice made every command after that import refuse the games in our cache)."""
    env = os.environ.get(ENV_DATA)
    if not env:
        return None
    folder = Path(env)
    if folder.expanduser() == PACKAGE_DEFAULT and not _has_games(folder):
        return None
    return folder


def data_root() -> Path | None:
    """The folder holding ``json_2.1.1`` if the games are already there, else None."""
    chosen = chosen_data()
    if chosen is not None:
        return chosen if _has_games(chosen) else None
    cached = cache_dir()
    return cached if _has_games(cached) else None


def verify(archive_dir: Path) -> Path:
    """Check the archive against ``SHA256SUMS`` in the same folder; returns the archive path."""
    sums = archive_dir / "SHA256SUMS"
    archive = archive_dir / ARCHIVE
    if not sums.is_file() or not archive.is_file():
        raise AlfworldDataError(f"{archive_dir} lacks {ARCHIVE} or SHA256SUMS")
    expected = None
    for line in sums.read_text().splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].lstrip("*") == ARCHIVE:
            expected = parts[0].lower()
    if expected is None:
        raise AlfworldDataError(f"{sums} has no line for {ARCHIVE}")
    digest = hashlib.sha256()
    with archive.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    if digest.hexdigest() != expected:
        raise AlfworldDataError(f"{archive} does not match its SHA256SUMS entry: the copy is damaged; fetch it again")
    return archive


def ensure_data(archive_dir: Path | None = None, target: Path | None = None) -> Path:
    """The games' folder, unpacking the verified archive into `target` (cache) if needed."""
    found = data_root()
    if found is not None:
        return found
    if chosen_data() is not None:
        raise AlfworldDataError(f"{ENV_DATA}={os.environ[ENV_DATA]} holds no json_2.1.1 folder; unset it or point it at the unpacked games")
    candidates = [archive_dir] if archive_dir else shared_archive_dirs()
    source = next((d for d in candidates if d is not None and (d / ARCHIVE).is_file()), None)
    if source is None:
        raise AlfworldDataError(
            "no ALFWorld games: put the archive folder (with SHA256SUMS) at ../shared/alfworld beside the repository, "
            f"or run `alfworld-download` and set {ENV_DATA} to its folder"
        )
    archive = verify(source)
    out = target or cache_dir()
    out.mkdir(parents=True, exist_ok=True)
    partial = out / ".unpacking"
    partial.mkdir(exist_ok=True)
    with tarfile.open(archive, "r:xz") as tar:
        tar.extractall(partial, filter="data")
    (partial / "json_2.1.1").rename(out / "json_2.1.1")
    partial.rmdir()
    return out


def game_files(split: str, root: Path | None = None) -> list[Path]:
    """Every game file of `split`, in a stable (sorted) order."""
    if split not in SPLITS:
        raise AlfworldDataError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
    base = root or data_root()
    if base is None:
        raise AlfworldDataError(f"no ALFWorld games found; run `labconsole alfworld setup` (or set {ENV_DATA})")
    files = sorted((base / "json_2.1.1" / split).glob(f"*/*/{GAME_FILE}"))
    if not files:
        raise AlfworldDataError(f"{base / 'json_2.1.1' / split} holds no {GAME_FILE} files")
    return files
