"""Argument types the commands and the benchmarks share."""

from __future__ import annotations

import argparse


def parse_seeds(text: str) -> list[int]:
    """``1-5`` or ``1,3,7`` or ``2-4,9``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    if not out:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}; use e.g. 1-5 or 1,3,7")
    return out
