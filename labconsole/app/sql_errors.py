"""How the Memory screen words a failed query: a syntax error as a syntax error, a refused
statement as a refusal, an unknown name as an unknown name (Textual-free)."""

from __future__ import annotations

import re

_KINDS = (
    ("Parser Error:", "syntax error"),
    ("Binder Error:", "unknown name"),
    ("Catalog Error:", "unknown table or function"),
    ("Conversion Error:", "type error"),
    ("Invalid Input Error:", "invalid input"),
)


def sql_error_text(message: str) -> str:
    """One or a few lines for the status line, from a BankError's text.

    ``query failed: Parser Error: syntax error at or near "SELEC"`` becomes
    ``syntax error at or near "SELEC" (line 1)``; a refusal (not a query, several statements)
    says the screen only reads; anything else is shown as it came.
    """
    text = message.strip()
    if text.startswith("query failed: "):
        text = text[len("query failed: "):]
    for prefix, kind in _KINDS:
        if text.startswith(prefix):
            body = text[len(prefix):].strip()
            first, _, rest = body.partition("\n")
            line = re.search(r"LINE (\d+):", rest)
            where = f" (line {line.group(1)})" if line else ""
            if kind == "syntax error" and first.lower().startswith("syntax error"):
                return f"{first}{where}: fix the SQL and run it again"
            return f"{kind}: {first}{where}"
    if " is not a query" in text or "statements given" in text:
        return f"the Memory screen only reads: {text}"
    return text
