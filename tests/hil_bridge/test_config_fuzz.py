"""Every scenario value, inside and just outside its declared range, and malformed lists:
a run either completes or is refused with one line and exit 2 — never a traceback.

Values are drawn per declared parameter from the parameter table itself (so a new key is
covered the day it is declared): numbers at and just past each bound, random values in
between, wrong types, and for list keys rows of the wrong length, NaN, wrong element
types and reversed intervals. The ``fault`` key's tables are drawn from the fault
catalogue the same way (so a new entry is covered the day it is declared): every target
and kind, each kind-specific parameter at, inside and past its declared range, bad
targets, kinds and keys, start times inside and outside the run. Each example is a short
lockstep or in-process run (0.2 s, no recording, no figures) through the real command line.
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
from hil_bridge.faults.catalogue import BY_NAME, CATALOGUE
from hil_bridge.faults.model import FaultParam
from hil_bridge.faults.table import FaultTables

SKIP = {"mode", "duration_s", "output.mcap", "output.figures", "gcs.url"}  # set per run below
SKIP.add("clock.state_dir")  # a directory the run writes into: not drawn at random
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
    if isinstance(shape, FaultTables):
        return st.lists(fault_tables(), max_size=3)
    return st.just([])


RUN_S = 0.2  # [s] every example's run length (below)
EXISTING_FILE = str(Path(__file__))  # a file that exists but is no recording
RECORDING = "<recording>"  # replaced by an (empty) recording file in the test


def _fault_param(p: FaultParam, valid: bool) -> st.SearchStrategy[object]:
    """A value for a fault parameter: inside its declared range (``valid``), or also at and
    past its bounds and of the wrong type."""
    if p.kind is str:
        good = list(p.choices) or [RECORDING]
        words = [*good, "", "nope", "/no/such/file", EXISTING_FILE]
        return (
            st.sampled_from(good)
            if valid
            else st.one_of(st.sampled_from(words), st.text(max_size=6))
        )
    lo = p.minimum if p.minimum is not None else -1e3
    hi = p.maximum if p.maximum is not None else 1e3
    step = 1 if p.kind is int or p.integers else 1e-6 * max(1.0, abs(hi))
    num: st.SearchStrategy[object] = (
        st.integers(int(lo), int(hi)) if p.kind is int or p.integers else st.floats(lo, hi)
    )
    edges = st.sampled_from([lo, hi, lo - step, hi + step])
    if p.kind is tuple:
        n = p.length or 2
        good = st.lists(num, min_size=n, max_size=n)
        if valid:
            return good
        bad = st.lists(st.one_of(num, edges, st.just(math.nan), st.just("a")), max_size=n + 2)
        return st.one_of(good, bad)
    if valid:
        return st.one_of(num, st.sampled_from([lo, hi]))
    return st.one_of(num, edges, st.sampled_from([math.nan, "x", True, [1]]))


@st.composite
def fault_cases(draw: st.DrawFn) -> tuple[dict[str, object], bool]:
    """One [[fault]] table and whether it lies inside every declared range: a catalogue
    entry with drawn parameters, three in four valid, the others broken somewhere."""
    entry = draw(st.sampled_from(CATALOGUE))
    valid = draw(st.integers(0, 3)) > 0
    table: dict[str, object] = {"target": entry.target, "kind": entry.kind}
    inside = st.floats(0.0, RUN_S - 0.01)
    table["start_s"] = draw(inside if valid else st.sampled_from([RUN_S, -1.0, "x", 1e9, 0.0]))
    if entry.duration != "forbidden" and draw(st.booleans()):
        lengths = st.floats(0.001, 5.0)
        table["duration_s"] = draw(lengths if valid else st.one_of(lengths, st.just(0.0)))
    for p in entry.params:
        if p.default is None or draw(st.booleans()):
            table[p.name] = draw(_fault_param(p, valid))
    if not valid and draw(st.booleans()):
        table[draw(st.sampled_from(["target", "kind", "colour"]))] = draw(
            st.sampled_from(["melt", 3, ""])
        )
    return table, valid


def fault_tables() -> st.SearchStrategy[dict[str, object]]:
    """[[fault]] tables (see :func:`fault_cases`)."""
    return fault_cases().map(lambda case: case[0])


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
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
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


@settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    cases=st.lists(fault_cases(), min_size=1, max_size=2),
    lockstep=st.integers(0, 5),
    full=st.booleans(),
)
def test_a_run_with_fault_tables_completes_or_is_refused_in_one_line(
    cases: list[tuple[dict[str, object], bool]],
    lockstep: int,
    full: bool,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    recording = tmp_path / "empty.rec"  # a tlog or candump log with no frame
    recording.write_bytes(b"")
    tables = [{k: str(recording) if v == RECORDING else v for k, v in t.items()} for t, _ in cases]
    argv = ["run", "spiral", "--out", str(tmp_path / "out"), *BASE, "--set", f"duration_s={RUN_S}"]
    argv += ["--set", f"mode={'lockstep' if lockstep else 'inprocess'}"]  # in process: refused
    argv += ["--set", f"actuators={'full' if full else 'ideal'}"]  # the jets and servos
    argv += ["--set", f"fault={_toml(tables)}"]
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert code in (0, 2, 3), (tables, code, err)
    entries = [BY_NAME[f"{t['target']}:{t['kind']}"] for t, _ in cases if all(v for _, v in cases)]
    if (
        lockstep
        and all(valid for _, valid in cases)
        and all(full or not e.requires for e in entries)
        and not any(e.name == "sim.run:abort" for e in entries)  # stops the run: exit 2
    ):
        assert code in (0, 3), (tables, code, err)  # inside every range: the run completes
    if code == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1, (tables, err)
        assert lines[0].startswith("tasr-fil run: error: ")


def test_the_fault_table_literals_parse() -> None:
    table = {"target": "fix", "kind": "jump", "start_s": 0.1, "offset": [1.0, math.nan]}
    got = tomllib.loads(f"v = {_toml([table])}")["v"][0]
    assert got["target"] == "fix" and got["offset"][0] == 1.0


def test_every_list_key_has_a_shape() -> None:
    for p in PARAMS:
        if p.kind is tuple:
            assert p.shape is not None, p.key


def test_the_toml_literals_parse() -> None:
    assert tomllib.loads(f"v = {_toml([1.0, math.nan, 'a'])}")["v"][0] == 1.0
