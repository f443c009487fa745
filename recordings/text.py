"""Text from a recording shown to a person: control characters escaped, length bounded.

A recording's metadata, topic names, attachment names and event text are the file's, not ours:
printed raw, ``\\x1b]...`` sequences would retitle, recolour or rewrite the user's terminal.
"""

from __future__ import annotations

import unicodedata
from typing import Any

#: Longest text shown for one field; the rest is elided.
MAX_SHOWN = 2000


def printable(value: Any, limit: int = MAX_SHOWN) -> str:
    """``value`` as one line of text a terminal shows as it is: every control character
    (C0, DEL, C1, line and paragraph separators, bidi overrides) written as ``\\xNN``/``\\uNNNN``."""
    text = value if isinstance(value, str) else str(value)
    out = []
    for ch in text[:limit]:
        if ch.isprintable() or (ch == " "):
            if unicodedata.category(ch) == "Cf":  # bidi overrides and other invisible format characters
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        elif ord(ch) < 0x100:
            out.append(f"\\x{ord(ch):02x}")
        else:
            out.append(f"\\u{ord(ch):04x}" if ord(ch) < 0x10000 else f"\\U{ord(ch):08x}")
    if len(text) > limit:
        out.append(f"... ({len(text) - limit} more characters)")
    return "".join(out)
