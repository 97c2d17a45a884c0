"""sawyer_trace.scenario.toml: the one TOML value writer reads back to what it wrote."""

from __future__ import annotations

import math
import sys

import pytest

from sawyer_trace.scenario import dumps_toml, load_scenario, scenario_from_dict, scenario_to_dict, toml_value

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

STRINGS = ["", "plain", 'a "quoted" \\ back', "é ü ✓ 😀", "tab\there", "line\nbreak\r\n", "\x00\x01\x1f\x7f\b\f",
           "\u202e reversed"]


@pytest.mark.parametrize("text", STRINGS)
def test_a_string_reads_back_as_itself(text):
    assert tomllib.loads(f"v = {toml_value(text)}")["v"] == text


def test_strings_are_written_as_they_are_but_for_quotes_backslashes_and_control_characters():
    assert toml_value('é "x" \\ \t') == '"é \\"x\\" \\\\ \t"'  # UTF-8 and tab as they are
    assert toml_value("a\nb\x7f\x01") == '"a\\nb\\u007f\\u0001"'


def test_numbers_booleans_and_lists():
    assert [toml_value(v) for v in (True, False, 3, 0.1, -0.0, 1e-300)] == ["true", "false", "3", "0.1", "-0.0",
                                                                            "1e-300"]
    assert toml_value([1, (2.5, "x"), []]) == '[1, [2.5, "x"], []]'
    assert math.isnan(tomllib.loads(f"v = {toml_value(math.nan)}")["v"])
    assert tomllib.loads(f"v = {toml_value([math.inf, -math.inf])}")["v"] == [math.inf, -math.inf]
    for bad in (None, {"a": 1}, object()):
        with pytest.raises(TypeError):
            toml_value(bad)


def test_a_scenario_with_newlines_in_its_text_writes_back_as_valid_toml():
    loaded = load_scenario("text", {"source.text": 'two\n"lines"\tand a tab'})
    data = scenario_to_dict(loaded.scenario)
    again = scenario_from_dict(tomllib.loads(dumps_toml(data)), base_dir=loaded.base_dir)
    assert again == loaded.scenario
