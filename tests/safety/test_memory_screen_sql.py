"""Issue 14, finding 1: the console's Memory screen cannot write the bank it shows."""

from __future__ import annotations

import time
from pathlib import Path

from textual.widgets import TextArea

from labconsole.app.app import LabConsoleApp
from labconsole.app.screens.memory import QueryFinished
from memory import Experience, ExperienceBank


async def _wait(pilot, predicate, timeout: float = 20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (value := predicate()):
            return value
        await pilot.pause(0.05)
    raise AssertionError("timed out")


async def test_memory_screen_refuses_a_write_hidden_behind_a_select(tmp_path: Path) -> None:
    path = tmp_path / "bank.duckdb"
    with ExperienceBank(path) as bank:
        bank.add_many([Experience(id="exp-00000000000a", kind="skill", task="ph", condition={}, payload={}, text="r", goal_text="g")])
    posted: list = []
    app = LabConsoleApp(None, memory=str(path), cursor_blink=False)
    async with app.run_test(size=(160, 48), message_hook=posted.append) as pilot:
        await pilot.press("f2")
        await _wait(pilot, lambda: [m for m in posted if isinstance(m, QueryFinished)])
        for query in ("SELECT 1; DELETE FROM experiences", "WITH x AS (SELECT 1) DELETE FROM experience_events", "FROM trials; DROP VIEW memory_growth"):
            app.screen.query_one(TextArea).text = query
            await pilot.press("ctrl+r")
            await pilot.pause(0.2)
            assert "only reads" in str(app.screen.query_one("#memory-status").render())
        # The allowed near case runs, and sees every row still there.
        app.screen.query_one(TextArea).text = "SELECT count(*) AS n FROM experiences"
        await pilot.press("ctrl+r")
        done = await _wait(pilot, lambda: [m for m in posted if isinstance(m, QueryFinished) and m.query.startswith("SELECT count")])
        assert done[-1].rows == [(1,)] and done[-1].error is None
        await pilot.press("f2")
        await pilot.press("q")
    with ExperienceBank(path, read_only=True) as bank:
        assert bank.sql("SELECT count(*) FROM memory_growth")[0] == ["count_star()"]
