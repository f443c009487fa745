"""The ``sim`` benchmark runs and reports its figures (it measures; it asserts nothing itself)."""

import argparse

from labconsole.benchmarks import sim as bench


def test_sim_benchmark_reports_its_figures():
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    out = bench.run(parser.parse_args(["--rounds", "1", "--no-camera"]))
    for key in ("realtime_factor", "pour_realtime_factor", "raw_mujoco_ratio", "ph_trial_lab_s"):
        assert out[key] > 0, key
    assert out["ph_trial_actions"] == 11
