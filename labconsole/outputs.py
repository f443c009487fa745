"""The one way a command writes a file a person named: never onto an input, never through a
symlink unless asked, never over an existing file without ``--force``, and atomically.

:func:`atomic_output` hands the writer a path in a fresh private folder beside the target; only
when the writer returns is the finished file moved into place (``rename(2)``: readers see the
old file or the new one, never half of one). On any failure the target is untouched and nothing
is left behind. Appending (``evolve --stream``) goes through :func:`open_append`, which refuses a
symlink or a special file. See docs/security.md.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Iterable, Iterator


class OutputError(OSError):
    """An output path that is refused; the message says why and what to do."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.strerror = message

    def __str__(self) -> str:
        return self.strerror


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def check_output(path: str | os.PathLike[str], *, inputs: Iterable[str | os.PathLike[str] | None] = (), force: bool = False,
                 follow_symlinks: bool = False, flag: str = "--force") -> Path:
    """The target ``path`` if it may be written; else :class:`OutputError` saying why."""
    target = Path(path)
    for given in inputs:
        if given is not None and (_same_file(target, Path(given)) or os.path.realpath(target) == os.path.realpath(given)):
            raise OutputError(f"{target} is also an input of this command ({given}); write the output to another file")
    if target.is_symlink() and not follow_symlinks:
        raise OutputError(f"{target} is a symbolic link (to {os.readlink(target)}); outputs are not written through links: "
                          "give the real path")
    if not target.parent.is_dir():
        raise OutputError(f"cannot write {target}: folder {target.parent} does not exist (create it, or write to an existing folder)")
    if target.exists():
        if target.is_dir():
            raise OutputError(f"{target} is a folder; give a file name")
        if not stat.S_ISREG(target.stat().st_mode):
            raise OutputError(f"{target} is not a regular file (a pipe, device or socket); give a file name")
        if not force:
            raise OutputError(f"{target} exists and is not replaced; give a new name, or {flag} to replace it")
    return target


@contextmanager
def atomic_output(path: str | os.PathLike[str], *, inputs: Iterable[str | os.PathLike[str] | None] = (), force: bool = False,
                  follow_symlinks: bool = False, flag: str = "--force") -> Iterator[Path]:
    """Yield a path to write the output to; on success it becomes ``path``, on failure it is gone.

    The yielded path does not exist yet and lies in a private folder beside ``path`` (same file
    system, so the final move is a rename). With ``follow_symlinks`` a link's target is replaced.
    """
    target = check_output(path, inputs=inputs, force=force, follow_symlinks=follow_symlinks, flag=flag)
    final = Path(os.path.realpath(target)) if follow_symlinks and target.is_symlink() else target
    staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
    try:
        staged = staging / final.name
        yield staged
        if not staged.is_file() or staged.is_symlink():
            raise OutputError(f"nothing was written for {target}")
        os.chmod(staged, 0o666 & ~_umask())
        if force:
            os.replace(staged, final)
        else:
            try:
                os.link(staged, final)  # fails if the name was taken meanwhile: never replaces
            except FileExistsError:
                raise OutputError(f"{target} appeared while the output was written; it is not replaced") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def open_append(path: str | os.PathLike[str], *, inputs: Iterable[str | os.PathLike[str] | None] = ()) -> IO[str]:
    """Open a log-like output for appending: a new or regular file only, never through a symlink."""
    target = Path(path)
    for given in inputs:
        if given is not None and os.path.realpath(target) == os.path.realpath(given):
            raise OutputError(f"{target} is also an input of this command ({given}); append to another file")
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(target, flags, 0o666)
    except OSError as exc:
        if target.is_symlink():
            raise OutputError(f"{target} is a symbolic link; outputs are not written through links: give the real path") from None
        raise OutputError(f"cannot append to {target}: {exc.strerror}") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OutputError(f"{target} is not a regular file (a pipe, device or socket); give a file name")
    os.set_blocking(fd, True)
    return os.fdopen(fd, "a", encoding="utf-8")
