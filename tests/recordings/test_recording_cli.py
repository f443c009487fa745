"""``labconsole recordings ...`` driven through its argparse plug-in."""

from __future__ import annotations

import argparse
import json

import pytest

from labconsole.commands import recordings as recordings_command


def _run(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog="labconsole")
    recordings_command.register(parser.add_subparsers())
    args = parser.parse_args(["recordings", *argv])
    return args.func(args)


def test_info_json_reports_trial_and_event_count(recording, trial_events, capsys):
    assert _run("info", str(recording[0]), "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert info["trial_id"] == "ph-s1-test" and info["events"] == len(trial_events)


def test_info_text_marks_an_unclosed_file(recording, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording[0].read_bytes()[: recording[1][30]])
    assert _run("info", str(cut)) == 0
    assert "NOT CLOSED" in capsys.readouterr().out


def test_recover_then_check_passes(recording, tmp_path, capsys):
    cut, fixed = tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
    cut.write_bytes(recording[0].read_bytes()[: recording[1][30] + 3])
    assert _run("check", str(cut), "--no-rerun") == 1
    assert _run("recover", str(cut), "-o", str(fixed)) == 0
    assert "recovered" in capsys.readouterr().out
    assert _run("check", str(fixed), "--no-rerun") == 0


@pytest.mark.parametrize("content, message", [(None, "no such recording"),
                                              (b"garbage!garbage!", "not an MCAP file"),
                                              (b"", "is empty")])
def test_bad_input_exits_1_with_a_one_line_error(tmp_path, capsys, content, message):
    path = tmp_path / "in.mcap"
    if content is not None:
        path.write_bytes(content)
    for command in (["info", str(path)], ["recover", str(path), "-o", str(tmp_path / "o.mcap")],
                    ["check", str(path)], ["export-rerun", str(path), "-o", str(tmp_path / "o.rrd")]):
        assert _run(*command) == 1
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err


def test_export_rerun_writes_the_rrd(recording, tmp_path):
    rrd = tmp_path / "out.rrd"
    assert _run("export-rerun", str(recording[0]), "-o", str(rrd)) == 0
    assert rrd.stat().st_size > 0
