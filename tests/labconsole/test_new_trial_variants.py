"""The New-trial dialog's lab variants field (issue 20): what it starts, what it refuses, where it says so."""

from __future__ import annotations

from dataclasses import replace

from console_snapshot_apps import run_screen_app
from console_testkit import fully_on_screen, wait_until
from textual.widgets import Input, Static

from labconsole.app.screens.new_trial import NewTrialScreen
from sim.variants import CATALOGUE


async def _open(pilot, app) -> NewTrialScreen:
    await pilot.press("n")
    await wait_until(pilot, lambda: isinstance(app.screen, NewTrialScreen) and app.screen.query("#nt-variants"), what="the New-trial dialog")
    return app.screen


async def test_an_unknown_variant_is_refused_beside_the_buttons_naming_the_known_ones(scripted_events):
    app = run_screen_app(scripted_events, pending=False)
    async with app.run_test(size=(80, 24)) as pilot:
        dialog = await _open(pilot, app)
        field = dialog.query_one("#nt-variants", Input)
        assert field.value == ""  # the running trial is on the plain bench
        field.value = "out_of_reach,mouldy_beaker"
        await pilot.press("ctrl+s")
        error = dialog.query_one("#nt-error", Static)
        said = str(error.render())
        assert said.startswith("Not started: lab variants: unknown lab variant 'mouldy_beaker'")
        assert all(name in said for name in CATALOGUE)
        assert app.focused is field and field.has_class("-invalid") and isinstance(app.screen, NewTrialScreen)
        assert fully_on_screen(app, dialog.query_one("#nt-start"))  # the buttons stay in view at 80x24


async def test_a_valid_composition_starts_the_trial_on_that_bench(scripted_events):
    app = run_screen_app(scripted_events, pending=False)
    async with app.run_test(size=(120, 36)) as pilot:
        app.run_screen.spec = replace(app.run_screen.spec, variants=("probe_dirty",))
        dialog = await _open(pilot, app)
        field = dialog.query_one("#nt-variants", Input)
        assert field.value == "probe_dirty"  # the running spec's variants to start from
        field.value = "small_beaker, probe_dirty"
        answers = []
        dialog.dismiss = answers.append  # what the dialog hands the run screen
        await pilot.press("ctrl+s")
        assert answers and answers[0].spec.variants == ("small_beaker", "probe_dirty")


def test_the_plan_is_of_the_variants_bench():
    from agents.goals import Goal
    from labconsole.trial_plan import bench_inventory, plan_command

    goal = Goal(task="ph", target_ph=5.0)
    command = plan_command(goal, "inner", 30, variants=("small_beaker", "probe_dirty"))
    assert command[command.index("--variant") + 1] == "small_beaker,probe_dirty"
    assert "--variant" not in plan_command(goal, "inner", 30)
    beaker = next(i for i in bench_inventory(goal, variants=("small_beaker",)) if i["id"] == "beaker")
    assert beaker["capacity_ml"] == 100.0 and beaker["sample_ml"] == 88.0
