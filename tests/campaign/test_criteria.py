"""Criteria: only comparisons, boolean operators, literals and summary keys; Kleene logic."""

from __future__ import annotations

import pytest

from hil_bridge.campaign import criteria
from hil_bridge.errors import ScenarioError

ROW = {
    "rms_settled.z": 0.004,
    "rms_settled.x": None,  # a run shorter than the settled window
    "timing.violations.deadline": 0,
    "firmware_state.final": "TRACKING",
    "parameters.beta": 5.0,
    "timing.uart.jetson_to_stm32.schedule_fits": True,
}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("rms_settled.z < 0.01", True),
        ("rms_settled.z >= 0.01", False),
        ("0 <= rms_settled.z < 0.005", True),
        ("0 <= rms_settled.z < 0.001", False),
        ("timing.violations.deadline == 0 and rms_settled.z < 0.01", True),
        ('firmware_state.final == "TRACKING"', True),
        ("firmware_state.final != 'FAILSAFE'", True),
        ("not rms_settled.z > 0.01", True),
        ("parameters.beta > -1", True),
        ("timing.uart.jetson_to_stm32.schedule_fits", True),
        ("timing.uart.jetson_to_stm32.schedule_fits == true", True),
        # unknown (a null key) goes through not/and/or as in SQL
        ("rms_settled.x < 0.01", None),
        ("not rms_settled.x < 0.01", None),
        ("rms_settled.x < 0.01 and rms_settled.z < 0.01", None),
        ("rms_settled.x < 0.01 and rms_settled.z > 0.01", False),
        ("rms_settled.x < 0.01 or rms_settled.z < 0.01", True),
        ("rms_settled.x < 0.01 or rms_settled.z > 0.01", None),
        ("rms.y < 0.01", None),  # a key the row lacks
        ('rms_settled.z < "a"', None),  # a number against a string cannot be decided
    ],
)
def test_evaluation(text: str, expected: bool | None) -> None:
    assert criteria.parse("c", text).evaluate(ROW) is expected


@pytest.mark.parametrize(
    ("text", "found"),
    [
        ("__import__('os').system('true')", "Call"),
        ("rms_settled.z.__class__ < 1", "has no key '__class__'"),
        ("rms_settled.z + 1 < 2", "BinOp"),
        ("rms_settled.z in (1, 2)", "operator In"),
        ("rms_settled.z is None", "operator Is"),
        ("[x for x in rms]", "ListComp"),
        ("lambda: 1", "Lambda"),
        ("rms['z'] < 1", "Subscript"),
        ("rms_settled.z < 0.01 if True else False", "IfExp"),
    ],
)
def test_anything_else_is_refused(text: str, found: str) -> None:
    with pytest.raises(ScenarioError) as err:
        criteria.parse("c", text, "camp.toml")
    assert found in str(err.value)
    assert str(err.value).startswith("camp.toml: criteria.c = ")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("text", "hint"),
    [
        ("rms_setled.z < 1", "the summary has no key 'rms_setled'"),
        ('firmware_state == "TRACKING"', "firmware_state is a table: name one of its keys (final"),
        ("timing.violations.late == 0", "timing.violations has no key 'late'"),
        ("beta.x < 1", "beta is a value, it has no key 'x'"),
        ("parameters.betta < 1", "betta is not a scenario parameter"),
        ("1 < 2", "not a constant"),
        ("rms_settled.z <", "a valid expression"),
        ("", "a non-empty string"),
    ],
)
def test_unknown_keys_and_bad_text_are_refused_with_a_hint(text: str, hint: str) -> None:
    with pytest.raises(ScenarioError, match=None) as err:
        criteria.parse("c", text)
    assert hint in str(err.value)


def test_the_keys_a_criterion_reads() -> None:
    c = criteria.parse("c", "rms_settled.z < 0.01 and (rms_settled.z > 0 or timing.fatal)")
    assert c.keys == ("rms_settled.z", "timing.fatal")


def test_a_long_expression_is_refused() -> None:
    with pytest.raises(ScenarioError, match="at most 1000 characters"):
        criteria.parse("c", " and ".join(["rms.z < 1"] * 200))
