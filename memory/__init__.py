"""DuckDB experience bank: schema, maintenance, forgetting, state-paired retrieval, SQL views.

Imports nothing else of the project; it owns its plain record types (`Experience`,
`Retrieved`, `MemoryChange`). See docs/memory.md.
"""

from .bank import ExperienceBank
from .records import KINDS, BankError, Experience, MemoryChange, Retrieved, UnknownExperience

__all__ = ["ExperienceBank", "Experience", "Retrieved", "MemoryChange", "BankError", "UnknownExperience", "KINDS"]
