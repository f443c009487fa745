"""What the CLI tests share: a finished command's exit status and output."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Result:
    rc: int
    out: str
    err: str

    @property
    def text(self) -> str:
        return self.out + self.err


def no_traceback(r: Result) -> None:
    """A user's mistake ends in one clear message, never in a Python traceback."""
    assert "Traceback" not in r.text, r.text[-3000:]
