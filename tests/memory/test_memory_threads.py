"""The console uses one bank from a trial thread and the UI thread at once."""

from __future__ import annotations

import threading

from memory import ExperienceBank

from memory_testkit import ph_skill


def test_concurrent_maintain_and_queries_do_not_interfere(bank: ExperienceBank) -> None:
    errors: list[BaseException] = []

    def trials() -> None:
        try:
            for n in range(40):
                bank.maintain([ph_skill(initial_ph=3.0 + (n % 14) * 0.5)], [], True, f"t{n}")
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    def ui() -> None:
        try:
            for _ in range(120):
                bank.sql("SELECT count(*) FROM memory_growth")
                bank.retrieve("ph", "bring the beaker to pH 5.0", {"initial_ph": 6.8}, log=False)
                bank.stats()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=trials), threading.Thread(target=ui)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert bank.tick == 40
