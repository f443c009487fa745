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


def lab_variants(text: str) -> tuple[str, ...]:
    """``small_beaker,probe_dirty``: lab variants that compose into one condition, checked
    (an unknown name is refused with the list of known ones)."""
    from sim.variants import parse_variants

    try:
        names = parse_variants(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not names:
        raise argparse.ArgumentTypeError("no lab variant named; give NAME[,NAME...] (labconsole scene --variant NAME shows what one changes)")
    return names


def add_variant_argument(p: argparse.ArgumentParser, *, repeat: str | None = None, console: bool = False) -> None:
    """``--variant NAME[,NAME...]`` (and ``--assistant``): the lab conditions the bench is set
    up with, the same for every method. ``repeat`` says what giving it more than once means
    (None: once only, the last one counts). ``console``: the command can open the console, where
    the person at it answers requests for help unless ``--assistant`` is given (its default is
    then None: the caller picks ``auto`` headless, the person in the console)."""
    from sim.variants import VARIANTS

    listing = "; ".join(f"{k}: {v}" for k, v in VARIANTS.items())
    more = f" Give it again for {repeat}." if repeat else ""
    p.add_argument("--variant", type=lab_variants, action="append" if repeat else "store", default=[] if repeat else (), metavar="NAME[,NAME...]",
                   help=f"lab conditions, composed when several are named with commas ({listing}).{more}")
    jobs = ("auto (a lab assistant does the jobs the bench supports: a station moved into reach, a new bottle; the trial's record "
            "says so) or never (nobody: every request is answered cannot)")
    if console:
        p.add_argument("--assistant", choices=["auto", "never"], default=None,
                       help=f"who answers the agent's requests for help: {jobs}. Headless the default is auto; in the console the person "
                            "at the console answers (a dialog: Done / Cannot) unless --assistant is given, which hands the requests to "
                            "that assistant there too")
    else:
        p.add_argument("--assistant", choices=["auto", "never"], default="auto",
                       help=f"who answers the agent's requests for help: {jobs} (default auto)")
