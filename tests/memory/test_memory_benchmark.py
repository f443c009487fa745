"""The retrieval benchmark runs at a small size and reports what it measured."""

from __future__ import annotations

import argparse

from labconsole.benchmarks import retrieval


def test_benchmark_reports_latency_percentiles_per_size() -> None:
    parser = argparse.ArgumentParser()
    retrieval.add_arguments(parser)
    result = retrieval.run(parser.parse_args(["--records", "300", "--queries", "20", "--sql-queries", "2"]))
    (size,) = result["sizes"]
    assert size["records"] == 300
    for key in ("retrieve", "retrieve_unlogged", "retrieve_sql"):
        assert size[key]["p50_ms"] <= size[key]["p99_ms"]
        assert size[key]["n"] == (2 if key == "retrieve_sql" else 20)


def test_benchmark_defaults_to_10k_and_100k() -> None:
    parser = argparse.ArgumentParser()
    retrieval.add_arguments(parser)
    assert parser.parse_args([]).records == [10_000, 100_000]
    assert retrieval.NAME == "retrieval"
