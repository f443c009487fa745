"""Where the ALFWorld games are found: the person's ALFWORLD_DATA, else the project's cache.

Importing the alfworld package sets ALFWORLD_DATA to its own default (~/.cache/alfworld) when
nobody set it; taken for a person's choice, it made every command after that import refuse the
games unpacked in the project's cache (found by a clean clone's CI run).
"""

from __future__ import annotations

import pytest

from sim.alfworld.data import PACKAGE_DEFAULT, AlfworldDataError, data_root, ensure_data


@pytest.fixture
def cached_games(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    (cache / "labevolver" / "alfworld" / "json_2.1.1").mkdir(parents=True)
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    return cache / "labevolver" / "alfworld"


def test_the_alfworld_packages_own_default_is_not_taken_for_a_choice(cached_games, monkeypatch):
    monkeypatch.setenv("ALFWORLD_DATA", str(PACKAGE_DEFAULT))
    if (PACKAGE_DEFAULT / "json_2.1.1").is_dir():
        pytest.skip("this machine has games in the alfworld package's default folder")
    assert data_root() == cached_games
    assert ensure_data() == cached_games


def test_a_folder_a_person_names_is_used_or_refused_by_name(cached_games, tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    (mine / "json_2.1.1").mkdir(parents=True)
    monkeypatch.setenv("ALFWORLD_DATA", str(mine))
    assert data_root() == mine
    monkeypatch.setenv("ALFWORLD_DATA", str(tmp_path / "empty"))
    assert data_root() is None
    with pytest.raises(AlfworldDataError, match="holds no json_2.1.1"):
        ensure_data()
