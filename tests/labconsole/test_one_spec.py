"""One spec for a trial run: the CLI, the New-trial dialog and a continual run all make a
``RunSpec``, and their goals all come from ``session.goal_for``."""

from __future__ import annotations

import argparse
from dataclasses import replace

import pytest

from agents.goals import Goal
from labconsole.experiments.continual import DEFAULT_TARGETS, EvolveConfig, trial_goal, trial_spec
from labconsole.session import RunSpec, goal_for


def _run_args(*argv: str) -> argparse.Namespace:
    from labconsole.commands.run import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["run", *argv])


def _evolve_args(*argv: str) -> argparse.Namespace:
    from labconsole.commands.evolve import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["evolve", *argv])


@pytest.mark.parametrize(("task", "goal"), [
    ("ph", Goal(task="ph", target_ph=5.0)),
    ("phec", Goal(task="phec", target_ph=6.0, target_ec_us_cm=300.0)),
    ("pour", Goal(task="pour", liquid="water", target_mass_g=20.0)),
])
def test_a_task_without_values_gets_the_default_goal(task, goal):
    assert goal_for(task) == goal


def test_the_cli_and_the_dialog_make_the_same_spec_from_the_same_values():
    from labconsole.app.screens.new_trial import build_spec
    from labconsole.commands.run import spec_from_args

    cli = spec_from_args(_run_args("--task", "phec", "--target", "6.5", "--target-ec", "320", "--method", "inner", "--seed", "4", "--max-steps", "30"))
    dialog = build_spec({"task": "phec", "target": "6.5", "target_ec": "320", "method": "inner", "policy": "planner", "seed": "4", "max_steps": "30"})
    assert dialog == cli


def test_the_dialog_keeps_the_lab_bank_and_recording_of_the_running_trial():
    from labconsole.app.screens.new_trial import build_spec

    base = RunSpec(goal=goal_for("ph"), lab_id="lab-7", profile_seed=3, memory="bank.duckdb", record="runs/", camera_events=False)
    spec = build_spec({"task": "pour", "mass": "12", "seed": "2"}, base)
    assert (spec.lab_id, spec.profile_seed, spec.memory, spec.record, spec.camera_events) == ("lab-7", 3, "bank.duckdb", "runs/", False)
    assert spec.goal == Goal(task="pour", liquid="water", target_mass_g=12.0) and spec.seed == 2


def test_the_dialog_refuses_a_goal_the_cli_refuses():
    from labconsole.app.screens.new_trial import build_spec

    with pytest.raises(ValueError, match="target pH 15"):
        build_spec({"task": "ph", "target": "15"})


def test_a_spec_crosses_to_the_lab_process_and_back_unchanged():
    spec = RunSpec(goal=goal_for("phec", target=6.4), method="react", seed=9, memory="m.duckdb", llm={"model": "m"})
    assert RunSpec.from_dict(spec.to_dict()) == spec


def test_the_continual_config_extends_the_spec_the_evolve_flags_make():
    from labconsole.commands.evolve import config_from_args
    from labconsole.commands.run import spec_from_args

    args = _evolve_args("--trials", "5", "--seed", "3", "--method", "inner", "--memory", "b.duckdb", "--max-steps", "40")
    cfg = config_from_args(args)
    assert isinstance(cfg, RunSpec) and RunSpec.of(cfg) == spec_from_args(args, llm={}, camera_events=False)
    assert (cfg.seed, cfg.method, cfg.memory, cfg.max_steps, cfg.target) == (3, "inner", "b.duckdb", 40, None)
    assert config_from_args(_evolve_args("--target", "5.5")).target == 5.5


def test_each_trial_runs_the_run_spec_with_its_own_goal_and_seed():
    cfg = EvolveConfig.of(RunSpec(goal=goal_for("ph", tolerance=0.1), method="inner", memory="b.duckdb", max_steps=50), trials=4)
    spec = trial_spec(cfg, 2)
    assert type(spec) is RunSpec
    assert spec == replace(RunSpec.of(cfg), goal=Goal(task="ph", target_ph=spec.goal.target_ph, ph_tolerance=0.1), seed=cfg.seed * 100_000 + 2, camera_events=False)
    assert spec.goal.target_ph in DEFAULT_TARGETS
    fixed = replace(cfg, fixed_target=True)
    assert {trial_goal(fixed, n).target_ph for n in range(1, 9)} == {5.0}


def test_a_run_of_a_task_builds_its_goal_and_replace_keeps_working():
    cfg = EvolveConfig.for_task("phec", trials=3, seed=2, method="inner", target_ec=320.0, lab="chemistry")
    assert cfg.goal == Goal(task="phec", target_ph=6.0, target_ec_us_cm=320.0) and cfg.seed == 2 and cfg.method == "inner" and cfg.target is None
    moved = replace(cfg, seed=5, first_trial=2, memory="x.duckdb")
    assert (moved.seed, moved.first_trial, moved.memory, moved.goal, moved.lab) == (5, 2, "x.duckdb", cfg.goal, "chemistry")
    assert EvolveConfig.for_task(target=5.5).target == 5.5
    with pytest.raises(TypeError, match="colour"):
        EvolveConfig(colour="red")


def test_the_evolve_json_config_keeps_its_keys():
    assert list(EvolveConfig().to_dict()) == ["task", "trials", "first_trial", "seed", "method", "policy", "lab", "lab_id", "profile_seed", "memory",
                                              "new_bottle_every", "target", "targets", "tolerance", "target_ec", "vary_sample", "max_steps",
                                              "forgetting", "max_records", "record", "strategist", "stream", "variants", "variant_turns", "turn_offset", "assistant"]


def test_the_dialogs_lab_variants_reach_the_spec_as_the_clis_do():
    from labconsole.app.screens.new_trial import build_spec
    from labconsole.commands.run import spec_from_args

    cli = spec_from_args(_run_args("--variant", "out_of_reach,probe_dirty"))
    dialog = build_spec({"task": "ph", "variants": " out_of_reach, probe_dirty "})
    assert dialog == cli and dialog.variants == ("out_of_reach", "probe_dirty")
    base = RunSpec(goal=goal_for("ph"), variants=("small_beaker",), assistant="console")
    assert build_spec({"task": "ph", "variants": ""}, base).variants == ()  # empty: the plain bench
    assert build_spec({"task": "ph", "variants": "tube_low"}, base).assistant == "console"  # who answers stays


def test_the_dialog_refuses_an_unknown_lab_variant_naming_the_known_ones():
    from labconsole.app.screens.new_trial import build_spec
    from labconsole.app.screens.trial_form import field_of
    from sim.variants import CATALOGUE

    with pytest.raises(ValueError) as refused:
        build_spec({"task": "ph", "variants": "out_of_reach,mouldy_beaker"})
    said = str(refused.value)
    assert "mouldy_beaker" in said and all(name in said for name in CATALOGUE) and field_of(said) == "variants"
    with pytest.raises(ValueError, match="sample_mass") as clash:  # two that change the same thing do not compose
        build_spec({"task": "ph", "variants": "small_beaker,sample_mass"})
    assert field_of(str(clash.value)) == "variants"


@pytest.mark.parametrize("flags, answers", [((), "console"), (("--assistant", "never"), "never"), (("--assistant", "auto"), "auto")])
def test_in_the_console_the_person_answers_requests_for_help_unless_assistant_is_given(monkeypatch, tmp_path, flags, answers):
    import sys

    import labconsole.app
    from labconsole.commands.run import handle

    opened = []
    monkeypatch.setattr(labconsole.app, "run_console", lambda spec, **kw: opened.append(spec) or 0)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    assert handle(_run_args("--no-record", "--memory", str(tmp_path / "bank.duckdb"), *flags)) == 0
    assert opened[0].assistant == answers
    assert spec_headless(flags).assistant == (answers if flags else "auto")  # headless: auto unless told


def spec_headless(flags):
    from labconsole.commands.run import spec_from_args

    return spec_from_args(_run_args(*flags))
