"""ground.cli.inputs.comma_list: every comma-separated option of the command line."""

from __future__ import annotations

import pytest

from ground.cli.inputs import BadInput, comma_list


def test_items_stripped_empty_dropped_and_converted():
    assert comma_list("--agents", " b, c,,d ") == ["b", "c", "d"]
    assert comma_list("--pinned", "1, 2", int, "agent ids") == [1, 2]
    assert comma_list("--at", "10,30.5", float) == [10.0, 30.5]
    assert comma_list("--hosts", None) == [] and comma_list("--hosts", " , ") == []


@pytest.mark.parametrize("text", ["1,x", "\u00b2", "1.5"])
def test_a_bad_item_is_one_line_naming_the_option_and_what_it_found(text):
    with pytest.raises(BadInput) as exc:
        comma_list("--pinned", text, int, "agent ids")
    assert str(exc.value) == f"--pinned: expected a comma-separated list of agent ids, " \
                             f"found {text!r}"
