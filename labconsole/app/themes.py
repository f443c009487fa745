"""The console's own themes. Widgets use theme variables ($primary, $success, ...), never colours."""

from __future__ import annotations

from textual.theme import Theme

LABEVOLVER = Theme(
    name="labevolver",
    primary="#4FB3BF",  # lab-glass teal: borders and titles
    secondary="#7A8BA8",
    accent="#F2B84B",  # amber: what needs a person's attention
    warning="#F2B84B",
    error="#E5534B",
    success="#57AB5A",
    foreground="#D8DEE9",
    background="#161B22",
    surface="#1C232C",
    panel="#242C37",
    dark=True,
)

LABEVOLVER_LIGHT = Theme(
    name="labevolver-light",
    primary="#1F7A8C",
    secondary="#56657F",
    accent="#B7791F",
    warning="#B7791F",
    error="#C53030",
    success="#2F855A",
    foreground="#1A202C",
    background="#F7F9FB",
    surface="#FFFFFF",
    panel="#E6EBF0",
    dark=False,
)

THEMES = (LABEVOLVER, LABEVOLVER_LIGHT)
