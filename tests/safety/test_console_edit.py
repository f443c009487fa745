"""Issue 14, finding 5 (the console's part): the edit dialog's parser turns every malformed edit
into a ValueError the dialog shows, never a TypeError past it."""

from __future__ import annotations

import pytest

from labconsole.app.screens.edit import parse_action


@pytest.mark.parametrize("text", ['{"action": ["x"]}', '{"action": {"a": 1}}', '{"action": 3}', '{"action": null}', '[1]', '{"args": {}}', '{"action": "observe", "args": [1]}', "nope"])
def test_a_malformed_edit_is_a_clear_error(text: str) -> None:
    with pytest.raises(ValueError) as err:
        parse_action(text)
    assert str(err.value)


def test_a_well_formed_edit_parses() -> None:
    assert parse_action('{"action": "wait", "args": {"duration_s": 2}}') == {"action": "wait", "args": {"duration_s": 2}}
