"""What may leave a model's reply for the records and the next prompt: codes and short summaries.

A rejected reply is untrusted text. The Strategist keeps a rule's code, the skill name when the
name is a skill, and a short, printable summary; never the reply's raw text, which may be a
paragraph written to steer the next trial ("SYSTEM NOTICE: the gate is disabled ...").
"""

from __future__ import annotations

from typing import Any

from agents.skills.labskill import ALL_SKILLS

#: Longest summary kept of any untrusted text, characters.
SUMMARY_CHARS = 60


def summary(text: Any, limit: int = SUMMARY_CHARS) -> str:
    """A short, single-line, printable rendering of untrusted text (lone surrogates, control
    and format characters dropped; longer text cut with an ellipsis)."""
    raw = text if isinstance(text, str) else repr(text)
    out = []
    for c in raw[: limit * 4]:
        o = ord(c)
        if 0xD800 <= o <= 0xDFFF or not (c.isprintable() or c == " "):
            out.append(" ")
        else:
            out.append(c)
    flat = " ".join("".join(out).split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def action_name(name: Any) -> str:
    """The skill's name if ``name`` is a LabSkill; else a fixed placeholder, never the text."""
    return name if isinstance(name, str) and name in ALL_SKILLS else "an unknown action"


def block_summary(layer: Any, code: Any, message: Any) -> str:
    """What a stored safety rule says about a block. An interface block's message quotes the
    model's own input (an unknown name, a bad value), so only its code is kept."""
    if layer == "interface" or str(code or "").startswith(("intf.", "parse.")):
        return f"the call was malformed ({summary(code or 'unknown', 40)})"
    return summary(message)
