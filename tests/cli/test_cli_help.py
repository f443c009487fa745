"""``--help`` of every command describes it and each of its arguments."""

from __future__ import annotations

import argparse

import pytest

from labconsole.cli import build_parser


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + (name,), sub
                yield from _commands(sub, prefix + (name,))


ALL = list(_commands(build_parser()))
#: Commands still being written by their owners in this round (their help is theirs to finish);
#: everything else must describe itself and every argument.
IN_PROGRESS = {"alfworld"}
CHECKED = [(n, p) for n, p in ALL if n[0] not in IN_PROGRESS]


def test_the_commands_the_issue_named_are_all_there():
    names = {" ".join(n) for n, _ in ALL}
    for name in ("recordings info", "recordings check", "recordings recover", "recordings export-rerun",
                 "memory stats", "memory show", "memory history", "memory rollback", "run", "evolve", "validate"):
        assert name in names


@pytest.mark.parametrize("name, parser", CHECKED, ids=[" ".join(n) for n, _ in CHECKED])
def test_every_command_has_a_description_and_every_argument_a_help(name, parser):
    assert parser.description and len(parser.description) > 30, name
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        assert action.help and action.help != argparse.SUPPRESS, (name, action.dest)


def test_run_help_gives_the_real_default_target_per_task_and_the_exit_codes():
    run = dict(ALL)[("run",)]
    text = " ".join(run.format_help().split())
    assert "default 5.0 for ph, 6.0 for phec" in text
    assert "3 the trial ran to its end without reaching its goal" in text
