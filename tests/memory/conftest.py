"""Fixtures for the experience-bank tests."""

from __future__ import annotations

from typing import Iterator

import pytest

from memory import ExperienceBank


@pytest.fixture
def bank() -> Iterator[ExperienceBank]:
    """A fresh in-memory bank."""
    b = ExperienceBank(":memory:")
    yield b
    b.close()
