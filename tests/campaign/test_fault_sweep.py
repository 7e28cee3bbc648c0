"""The catalogue axis and the fault-sweep campaign: the catalogue's entries as an axis, read
when the campaign is loaded, injected and judged as the fault matrix does."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from hil_bridge.campaign import design, engine, fault_axis, progress, report, spec, table
from hil_bridge.cli import main
from hil_bridge.commands import faults as faults_command
from hil_bridge.errors import ScenarioError
from hil_bridge.faults import catalogue, matrix
from tests.campaign.helpers import write

SUBSET = """
[campaign]
name = "sub"
base = "spiral"

[set]
duration_s = 3.0

[[axis]]
key = "fault"
catalogue = ["stm32:overrun", "*:replay", "sim.run:abort", "act.jet:off"]
start_s = [1.0]

[criteria]
deadline = "timing.violations.deadline >= 0"
"""
OPTIONS = ["--workers", "2", "--dashboard", "none", "--quiet"]


def _recordings(folder: Path) -> dict[str, Path]:
    paths = fault_axis.baseline_paths(folder)
    for p in paths.values():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"")
    return paths


def test_the_sweep_is_every_catalogue_entry_at_every_start_and_seed(tmp_path: Path) -> None:
    s = spec.load("fault-sweep")
    fault, start, seed = s.axes
    assert [p[0] for p in fault.points] == [e.name for e in catalogue.CATALOGUE]
    assert start.keys == (fault_axis.START_KEY,) and start.points == ((10.0,), (25.0,))
    assert seed.keys == ("seed",) and len(seed.points) == 3
    assert design.size(s) == len(catalogue.CATALOGUE) * 2 * 3
    assert [c.name for c in s.criteria] == [fault_axis.CRITERION]
    assert s.recordings_needed() == {"tlog", "log"}  # the two replay entries
    d = design.build(s, recordings=_recordings(tmp_path))
    assert len(d.rows) == design.size(s) and d.duplicates == 0
    names = [r.values["fault"] for r in d.rows]
    assert set(names) == set(catalogue.BY_NAME)


def test_a_new_catalogue_entry_is_in_the_sweep_without_an_edit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    base = catalogue.BY_NAME["depth:bias"]
    extra = dataclasses.replace(base, kind="sag")  # a new kind of an existing target
    monkeypatch.setattr(matrix, "CATALOGUE", (*catalogue.CATALOGUE, extra))
    s = spec.load("fault-sweep")
    assert s.axes[0].points[-1] == ("depth:sag",)
    assert design.size(s) == (len(catalogue.CATALOGUE) + 1) * 2 * 3


def test_each_row_injects_its_entry_as_the_fault_matrix_does(tmp_path: Path) -> None:
    s = spec.load("fault-sweep")
    recordings = _recordings(tmp_path)
    d = design.build(s, recordings=recordings)
    base = d.base
    for name in ("act.servo:stuck", "uart.jetson:replay", "can.bus:replay", "jetson:crash"):
        row = next(r for r in d.rows if r.values == {"fault": name, "fault.start_s": 25.0,
                                                     "seed": 0})  # fmt: skip
        (job,) = matrix.jobs(base, [catalogue.BY_NAME[name]], 25.0, 0.0, recordings)
        assert row.config.fault == job.cfg.fault
        assert row.config.actuators == job.cfg.actuators
    servo = next(r for r in d.rows if r.values["fault"] == "act.servo:stuck")
    assert servo.config.actuators == "full"  # the rig the entry requires
    replay = next(r for r in d.rows if r.values["fault"] == "uart.jetson:replay")
    assert replay.config.fault[0].value("file") == str(recordings["tlog"])


def _row(name: str, status: str = "ok", **record: object) -> dict[str, object]:
    rec = {"origin": "fault[0]", "as_expected": False, **record}
    return {
        "axis.fault": name,
        "status": status,
        "error": "RunAborted: run stopped at t = 1.001 s (fault[0])" if status == "error" else None,
        "faults": json.dumps([rec]) if status == "ok" else None,
    }


@pytest.mark.parametrize(
    ("row", "expected"),
    [
        (_row("imu.yaw:stuck", as_expected=True), True),
        (_row("imu.yaw:stuck", as_expected=False), False),
        (_row("sim.run:abort", status="error"), True),  # the stop is its documented reaction
        (_row("stm32:hang", status="error"), False),  # any other entry must not stop the run
        (_row("imu.yaw:stuck", status="lost"), None),
        ({**_row("imu.yaw:stuck", as_expected=True), "axis.fault": "no:such"}, None),
    ],
)
def test_as_documented_is_the_matrix_judgement(row: dict[str, object], expected: object) -> None:
    assert fault_axis.Reaction().evaluate(row) is expected
    name = str(row["axis.fault"])
    if expected is not None:
        record = fault_axis.fault_record(row)
        verdict = None if record is None else record["as_expected"]
        entry = catalogue.BY_NAME[name]
        assert matrix.as_documented(entry, verdict, fault_axis.aborted(row)) is expected


def test_in_the_sweep_the_crash_rehearsal_passes_and_another_stop_is_an_error(
    tmp_path: Path,
) -> None:
    d = design.build(spec.load("fault-sweep"), recordings=_recordings(tmp_path))
    stopped = {"status": "error", "error": "RunAborted: run stopped at t = 10.001 s (fault[0])"}
    abort = next(r for r in d.rows if r.values["fault"] == "sim.run:abort")
    row = engine.make_row(d, abort, stopped, None)
    assert row["pass.as_documented"] is True and row["passed"] is True
    assert progress.outcome(row) == "passed"
    hang = next(r for r in d.rows if r.values["fault"] == "stm32:hang")
    row = engine.make_row(d, hang, stopped, None)
    assert row["pass.as_documented"] is False and row["passed"] is None
    assert progress.outcome(row) == "error"


@pytest.mark.parametrize(
    ("axis", "expected"),
    [
        ('key = "fault"\ncatalogue = "melt:*"\nstart_s = [1.0]',
         "axis.catalogue = 'melt:*' is not allowed: a glob matching a catalogue entry"),
        ('key = "fault"\ncatalogue = 3\nstart_s = [1.0]',
         "axis.catalogue = 3 is not allowed: a glob over target:kind"),
        ('key = "fault"\ncatalogue = "*"', "axis.start_s = '(missing)' is not allowed"),
        ('key = "fault"\ncatalogue = "*"\nstart_s = [1.0, 1.0]',
         "axis.start_s = [1.0, 1.0] is not allowed: a non-empty list of distinct times"),
        ('key = "beta"\ncatalogue = "*"\nstart_s = [1.0]', "axis.key = 'beta' is not allowed"),
        ('key = "fault"\ncatalogue = "*"\nstart_s = [1.0]\nvalues = [1]',
         "axis.values = '(unknown key)' is not allowed"),
        ('key = "fault"\ncatalogue = "*"\nstart_s = [5.0]',
         "fault[0].start_s = 5.0 is not allowed: a time before the end of the run"),
    ],
)  # fmt: skip
def test_a_bad_catalogue_axis_is_refused_in_one_line(
    tmp_path: Path, axis: str, expected: str
) -> None:
    text = f'[campaign]\nbase = "spiral"\n[set]\nduration_s = 3.0\n[[axis]]\n{axis}\n'
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        design.build(spec.load(str(path)), recordings=_recordings(tmp_path))
    message = str(err.value)
    assert "\n" not in message and str(path) in message and expected in message, message


def test_its_criterion_name_is_taken_and_a_replay_needs_the_baseline(tmp_path: Path) -> None:
    text = SUBSET + 'as_documented = "rms.z < 1"\n'
    with pytest.raises(ScenarioError) as err:
        spec.load(str(write(tmp_path, text)))
    assert "criteria.as_documented = 'rms.z < 1' is not allowed: another name" in str(err.value)
    s = spec.load(str(write(tmp_path, SUBSET)))
    with pytest.raises(ScenarioError, match="a fault with a baseline recording to replay"):
        design.build(s)


@pytest.mark.slow
def test_a_catalogue_campaign_agrees_with_the_fault_matrix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, SUBSET)
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), *OPTIONS]) in (0, 1)
    printed = capsys.readouterr().out
    assert "baseline: the fault-free base run recorded in" in printed
    got = {r["axis.fault"]: r for r in table.read(out)}
    names = ["act.jet:off", "uart.jetson:replay", "can.bus:replay", "stm32:overrun",
             "sim.run:abort"]  # fmt: skip
    assert sorted(got) == sorted(names)
    abort = got["sim.run:abort"]
    assert abort["status"] == "error" and abort["error"].startswith("RunAborted: ")
    assert abort["pass.as_documented"] is True  # the stop is its documented reaction
    assert abort["pass.deadline"] is None  # no summary: an expression is unknown,
    assert abort["passed"] is None  # so the row did not pass (the sweep has no expression)
    # the matrix's own runs of the same configs give the same verdicts
    s = spec.load(str(path))
    d = design.build(s, recordings=fault_axis.baseline_paths(out))
    for r in d.rows:
        job = matrix.MatrixJob(str(r.values["fault"]), r.config, 1.0, None, 0.0)
        verdict = faults_command.run_job(job).as_expected
        assert got[job.entry]["pass.as_documented"] is verdict, job.entry
    # a replay row is reproducible: rerun replays the same baseline file
    n = got["uart.jetson:replay"]["row"]
    assert main(["campaign", "rerun", str(out), str(n)]) == 0
    assert "byte-identical" in capsys.readouterr().out
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "## Faults × start time" in md and "| fault | documented | start 1 s |" in md
    assert "| `sim.run:abort` | TRACKING, not detectable | 1/1 |" in md
    # the report is drawn again from the table alone, the judgement with it
    rows = table.read(out)
    again = tmp_path / "again"
    again.mkdir()
    written = report.write(s, rows, again, str(out))
    assert written[0].read_text(encoding="utf-8") == md
    assert engine.tally(rows)["lost"] == 0


@pytest.mark.slow
def test_the_builtin_fault_sweep_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep"
    code = main(["campaign", "fault-sweep", "--out", str(out), "--max-runs", "2", *OPTIONS])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert f"2 runs of {design.size(spec.load('fault-sweep'))} of spiral in lockstep" in printed
    rows = table.read(out)
    assert [(r["axis.fault"], r["axis.fault.start_s"], r["axis.seed"]) for r in rows] == [
        ("fix:off", 10.0, 0),
        ("fix:off", 10.0, 1),
    ]
    assert all(isinstance(r["pass.as_documented"], bool) for r in rows)
    assert (out / "baseline" / "run.tlog").is_file() and (out / "baseline" / "run.log").is_file()
    assert "| `fix:off` | DEGRADED, stale |" in (out / "report.md").read_text(encoding="utf-8")
