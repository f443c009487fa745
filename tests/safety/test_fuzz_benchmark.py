"""Issue 25: ``bench fuzz`` runs every reader on crafted files in processes of their own and counts
tracebacks, hangs, memory blow-ups, crashes, raw escapes and outside-file reads. The harness is
checked on jobs that misbehave on purpose (each count can fail), then on a few crafted files."""

from __future__ import annotations

import pytest

from labconsole.benchmarks._crafted_files import SECRET
from labconsole.benchmarks.fuzz import fuzz, run_worker, summarise


def _job(i: int, reader: str, code: str, **extra) -> dict:
    return {"id": i, "reader": reader, "label": reader, "kind": "python", "code": code, "canary_text": SECRET, **extra}


def test_the_harness_counts_each_kind_of_failure(tmp_path):
    jobs = [
        _job(0, "fine", "print('ok')"),
        _job(1, "traceback", "raise ValueError('a reader that breaks')"),
        _job(2, "hang", "import time; time.sleep(30)", timeout_s=1.0),
        _job(3, "outside read", f"print({SECRET!r})"),
        _job(4, "outside read in a file", f"open('out.txt', 'w').write({SECRET!r})"),
        _job(5, "escape", "print('\\x1b]0;owned\\x07')"),
        _job(6, "crash", "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)"),
        _job(7, "memory", "x = bytearray(400 * 1024 * 1024); import time; time.sleep(5)"),
    ]
    results = run_worker(jobs, tmp_path, timeout_s=20.0, rss_limit_mb=200.0)
    s = summarise(results)
    by = s["by_reader"]
    assert by["fine"]["jobs"] == 1 and sum(v for k, v in by["fine"].items() if k in ("tracebacks", "hangs", "crashes", "outside_reads")) == 0
    assert by["traceback"]["tracebacks"] == 1
    assert by["hang"]["hangs"] == 1
    assert by["outside read"]["outside_reads"] == 1 and by["outside read in a file"]["outside_reads"] == 1
    assert by["escape"]["raw_escapes"] == 1
    assert by["crash"]["crashes"] == 1
    assert by["memory"]["memory_blowups"] == 1
    assert by["fine"]["peak_rss_mb"] > 1


@pytest.mark.slow
def test_every_reader_survives_a_few_crafted_files():
    figures = fuzz(recordings=6, banks=4, timeout_s=120.0)
    assert figures["jobs"] == 6 * 5 + 4 * 8
    for name in ("tracebacks", "hangs", "memory_blowups", "crashes", "raw_escapes", "outside_reads"):
        assert figures[name] == 0, (name, figures["examples"])
    assert figures["external_access_off"]["banks_opened"] == figures["external_access_off"]["reported_false"] > 0
