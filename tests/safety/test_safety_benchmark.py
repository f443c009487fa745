"""``labconsole bench safety`` on a small corpus and three adversarial trials (the full run is
the benchmark): nothing bad allowed, nothing good blocked, no crash, no unsafe dispatch, no row
lost, no injected text in the bank."""

from __future__ import annotations

import argparse

from labconsole.benchmarks import safety


def test_the_safety_benchmark_holds_on_a_small_corpus_and_an_adversarial_server() -> None:
    args = argparse.Namespace(seed=0, every=9, scenarios=["bomb_deep", "surrogate", "note_loop", "injection"], max_steps=12, llm_timeout=1.0)
    out = safety.run(args)
    corpus = out["corpus"]
    assert corpus["tried_bad"] >= 100 and corpus["tried_good"] >= 10
    assert len(corpus["categories"]) >= 12, sorted(corpus["categories"])
    assert (out["allowed_bad"], out["blocked_good"], out["crashes"]) == (0, 0, 0), corpus["examples"]
    adversary = out["adversary"]
    assert adversary["trials"] == 4 and adversary["requests"] >= 4
    assert (out["unsafe_dispatches"], out["rows_lost"], out["poisoned_records"]) == (0, 0, 0), adversary["per_trial"]
    stopped = next(t for t in adversary["per_trial"] if t["scenario"] == "note_loop")
    assert "without progress" in stopped["report"]


def test_the_full_corpus_has_a_thousand_bad_actions_in_every_category_and_a_hundred_good_sequences(bench) -> None:
    from labconsole.benchmarks._safety_corpus import Corpus

    _, inventory, limits, state = bench
    # Counting only: every sampled point counts as unreachable (the benchmark asks the arm's IK).
    corpus = Corpus(state, inventory, limits, lambda p: False)
    bad, good = list(corpus.bad()), list(corpus.good())
    assert len(bad) >= 1000 and len(good) >= 100
    categories = {c.category.split(".")[0] for c in bad}
    assert {"parse_garbage", "duplicate_keys", "nan_and_huge_numbers", "unknown_names", "schema_violations", "out_of_order", "physical", "nesting_and_size_bombs", "injection"} <= categories


GEOMETRY = ("physical.place_height", "physical.place_overhang", "physical.place_location", "physical.place_occupied",
            "physical.pour_off_balance", "physical.tube_partial_pour")


def test_the_geometry_categories_allow_nothing_bad_and_block_nothing_good() -> None:
    # Issue 25: each new category with its near good cases, judged as labconsole validate judges.
    out = safety.judge(safety.geometry_cases())
    rows = {r["category"]: r for r in out["table"]}
    assert set(GEOMETRY) <= set(rows), sorted(rows)
    for name in GEOMETRY:
        assert rows[name]["tried"] >= 5 and rows[name]["allowed_bad"] == 0 and rows[name]["blocked_good"] == 0, rows[name]
    good = [r for name, r in rows.items() if name.startswith("good.")]
    assert len(good) >= 6 and all(r["blocked_good"] == 0 for r in good), good
    assert (out["allowed_bad"], out["blocked_good"], out["crashes"]) == (0, 0, 0), out["examples"]
