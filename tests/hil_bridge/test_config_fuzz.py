"""Every scenario value, inside and just outside its declared range, and malformed lists:
a run either completes or is refused with one line and exit 2 — never a traceback.

Values are drawn per declared parameter from the parameter table itself (so a new key is
covered the day it is declared): numbers at and just past each bound, random values in
between, wrong types, and for list keys rows of the wrong length, NaN, wrong element
types and reversed intervals. Each example is a short lockstep or in-process run
(0.2 s, no recording, no figures) through the real command line.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil_bridge.cli import main
from hil_bridge.config import PARAMS, Param
from hil_bridge.config.fields import Choices, Interval, IntRow, Rows, Vector

SKIP = {"mode", "duration_s", "output.mcap", "output.figures", "gcs.url"}  # set per run below
BASE = ["--quiet", "--set", "output.mcap=false", "--set", "output.figures=false"]


def _number_values(p: Param) -> st.SearchStrategy[object]:
    lo, hi = p.minimum, p.maximum
    cases: list[object] = []
    step = 1 if p.kind is int else 1e-6
    for bound, sign in ((lo, -1), (hi, 1)):
        if bound is not None:
            inside = int(bound) if p.kind is int else float(bound)
            cases += [inside, inside + sign * step * (1 if p.kind is int else max(1.0, abs(bound)))]
    inner = (
        st.integers(int(lo if lo is not None else -1e6), int(hi if hi is not None else 1e6))
        if p.kind is int
        else st.floats(lo if lo is not None else -1e6, hi if hi is not None else 1e6)
    )
    return st.one_of(st.sampled_from(cases or [0]), inner, st.sampled_from(["x", True, math.nan]))


def _row(shape: Vector | IntRow) -> st.SearchStrategy[list[object]]:
    if isinstance(shape, Vector):
        n = shape.length
        elem: st.SearchStrategy[object] = (
            st.integers(-10, 10)
            if shape.kind is int
            else st.floats(shape.minimum or -10.0, shape.maximum or 10.0)
        )
    else:
        n = len(shape.names)
        elem = st.integers(0, 5000)
    good = st.lists(elem, min_size=n, max_size=n)
    bad = st.lists(st.one_of(elem, st.just(math.nan), st.just("a"), st.just(1.5)), max_size=n + 2)
    return st.one_of(good, bad)


def _list_values(p: Param) -> st.SearchStrategy[object]:
    shape = p.shape
    if isinstance(shape, Vector | IntRow):
        return _row(shape)
    if isinstance(shape, Rows):
        return st.lists(_row(shape.row), max_size=4)
    if isinstance(shape, Choices):
        return st.lists(st.sampled_from([*shape.choices, "latency"]), max_size=4)
    if isinstance(shape, Interval):
        ends = st.floats(-1.0, 40.0)
        return st.one_of(st.just([]), st.lists(ends, min_size=0, max_size=3))
    return st.just([])


def _values(p: Param) -> st.SearchStrategy[object]:
    if p.kind is bool:
        return st.sampled_from([True, False, 1, "yes"])
    if p.kind is str:
        words = [*p.choices, "", "nope", "../../x", "a" * 80]
        return st.one_of(st.sampled_from(words), st.text(max_size=8))
    if p.kind in (int, float):
        return _number_values(p)
    return _list_values(p)


def _toml(value: object) -> str:
    """The value as a TOML literal for ``--set`` (NaN as ``nan``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


FUZZED = [p for p in PARAMS if p.key not in SKIP]


@st.composite
def overrides(draw: st.DrawFn) -> list[str]:
    chosen = draw(
        st.lists(st.sampled_from(FUZZED), min_size=1, max_size=3, unique_by=lambda p: p.key)
    )
    out = [f"{p.key}={_toml(draw(_values(p)))}" for p in chosen]
    out.append(f"mode={draw(st.sampled_from(['lockstep', 'inprocess']))}")
    return out


@settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(sets=overrides())
def test_a_run_completes_or_is_refused_in_one_line(
    sets: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "spiral", "--out", str(tmp_path / "out"), *BASE, "--set", "duration_s=0.2"]
    for s in sets:
        argv += ["--set", s]
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert code in (0, 2, 3), (sets, code, err)
    if code == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1, (sets, err)
        assert lines[0].startswith("tasr-fil run: error: ")


def test_every_list_key_has_a_shape() -> None:
    for p in PARAMS:
        if p.kind is tuple:
            assert p.shape is not None, p.key


def test_the_toml_literals_parse() -> None:
    assert tomllib.loads(f"v = {_toml([1.0, math.nan, 'a'])}")["v"][0] == 1.0
