"""Regenerate docs/images/console.svg: the run screen on a live trial of the real lab.

A first trial fills an experience bank; the second opens in the console (risky mode) and is
photographed while a dispense waits for approval, with its preview shown.

    MUJOCO_GL=egl python tests/labconsole/data/make_console_screenshot.py
    chromium-headless-shell --screenshot=docs/images/console.png --window-size=2000,1100 docs/images/console.svg
"""

from __future__ import annotations

import asyncio
import tempfile
import time
from pathlib import Path

from agents.goals import Goal
from labconsole.app.app import LabConsoleApp
from labconsole.app.messages import ApprovalRequested, PreviewReady
from labconsole.app.settings import ConsoleSettings
from labconsole.session import RunSpec, Session, open_bank, open_lab, run_trial

OUT = Path(__file__).resolve().parents[3] / "docs" / "images" / "console.svg"


async def photograph(bank: str) -> None:
    posted: list = []
    spec = RunSpec(goal=Goal(task="ph", target_ph=5.0), seed=2, memory=bank)
    app = LabConsoleApp(spec, approval="risky", settings=ConsoleSettings(), cursor_blink=False)
    async with app.run_test(size=(200, 50), message_hook=posted.append) as pilot:
        deadline = time.monotonic() + 120
        while not any(isinstance(m, ApprovalRequested) and m.action["action"] == "dispense" for m in posted):
            if app.run_screen.pending is not None:  # approve pours met on the way
                await pilot.press("a")
            assert time.monotonic() < deadline, "no dispense to approve"
            await pilot.pause(0.05)
        await pilot.press("p")
        while not any(isinstance(m, PreviewReady) for m in posted):
            await pilot.pause(0.05)
        await pilot.pause(1.0)  # plots and log flush
        OUT.parent.mkdir(parents=True, exist_ok=True)
        app.save_screenshot(filename=OUT.name, path=str(OUT.parent))
        await pilot.press("q")


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        bank = str(Path(tmp) / "bank.duckdb")
        session = Session(open_lab(), open_bank(bank))
        try:
            run_trial(session, RunSpec(goal=Goal(task="ph", target_ph=5.0), seed=1, camera_events=False))
        finally:
            session.close()
        asyncio.run(photograph(bank))
    print(OUT)


if __name__ == "__main__":
    main()
