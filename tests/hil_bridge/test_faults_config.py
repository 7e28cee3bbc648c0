"""The ``fault`` key: [[fault]] tables and the ``--fault`` shorthand, validated like every
other scenario value (one-line refusals naming the table and the key), the ``faults.*``
aliases, and the rules that need the rest of the scenario."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from hil_bridge import config
from hil_bridge.cli import main
from hil_bridge.commands.inspect_scan import scenario_from_metadata
from hil_bridge.errors import ScenarioError
from hil_bridge.faults.model import FaultSpec
from hil_bridge.faults.table import alias_specs, parse_shorthand

SPIRAL = config.load("spiral")


def load_toml(text: str, tmp_path: Path) -> config.Config:
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    return config.load(str(path))


GOOD = """
name = "f"
duration_s = 10.0
[[fault]]
target = "imu.yaw"
kind = "stuck"
start_s = 3
duration_s = 2.5

[[fault]]
target = "fix"
kind = "jump"
start_s = 4.0
offset = [1, -0.5]

[[fault]]
target = "can.bus"
kind = "drop"
start_s = 1
ids = [0x110]
"""


def test_fault_tables_load_into_typed_records(tmp_path: Path) -> None:
    cfg = load_toml(GOOD, tmp_path)
    stuck, jump, drop = cfg.fault
    assert stuck == FaultSpec("imu.yaw", "stuck", 3.0, 2.5, ())
    assert (stuck.start_us, stuck.end_us, stuck.origin) == (3_000_000, 5_500_000, "fault[0]")
    assert jump.duration_s is None and jump.end_us is None
    assert jump.value("offset") == (1.0, -0.5)
    assert drop.value("ids") == (0x110,) and drop.value("probability") == 0.01  # the default


def test_to_dict_gives_back_the_tables_and_they_load_again(tmp_path: Path) -> None:
    cfg = load_toml(GOOD, tmp_path)
    flat = cfg.to_dict()
    assert flat["fault"][0] == {
        "target": "imu.yaw", "kind": "stuck", "start_s": 3.0, "duration_s": 2.5
    }  # fmt: skip
    assert "duration_s" not in flat["fault"][1]
    # how replay rebuilds a recorded scenario from the recording's metadata
    meta = {"scenario": {"json": json.dumps(flat, sort_keys=True), "source": "s.toml"}}
    assert scenario_from_metadata(meta).fault == cfg.fault


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('target = "imu.yaw"\nkind = "melt"\nstart_s = 1',
         "fault[1].kind = 'melt' is not allowed: one of 'off', 'stuck'"),
        ('target = "gyro"\nkind = "off"\nstart_s = 1',
         "fault[1].target = 'gyro' is not allowed: one of 'fix', 'imu.yaw'"),
        ('target = "fix"\nkind = "off"', "fault[1].start_s = '(missing)' is not allowed"),
        ('target = "fix"\nkind = "off"\nstart_s = -1', "fault[1].start_s = -1 is not allowed"),
        ('target = "fix"\nkind = "off"\nstart_s = 1\nduration_s = 0',
         "fault[1].duration_s = 0 is not allowed: a number > 0"),
        ('target = "fix"\nkind = "noise"\nstart_s = 1\nstd = -0.1',
         "fault[1].std = -0.1 is not allowed: a number >= 0 and <= 100 [m]"),
        ('target = "fix"\nkind = "noise"\nstart_s = 1\nsigma = 0.1',
         "fault[1].sigma = 0.1 is not allowed: a key of fix:noise: target, kind, start_s, "
         "duration_s, std"),
        ('target = "fix"\nkind = "bias"\nstart_s = 1\noffset = [1]',
         "fault[1].offset = [1] is not allowed: a list of 2 numbers"),
        ('target = "jetson"\nkind = "crash"\nstart_s = 1\nduration_s = 1',
         "fault[1].duration_s = 1 is not allowed: omitted: jetson:crash is an event"),
        ('target = "uart.jetson"\nkind = "replay"\nstart_s = 1',
         "fault[1].file = '(missing)' is not allowed: a string (a file path) (required)"),
        ('target = "uart.jetson"\nkind = "replay"\nstart_s = 1\nfile = "/no/such.tlog"',
         "fault[1].file = '/no/such.tlog' is not allowed: an existing file"),
        ('target = "fix"\nkind = "off"\nstart_s = 20', "fault[1].start_s = 20.0 is not allowed: "
         "a time before the end of the run (duration_s = 10 s)"),
        ('target = "act.jet"\nkind = "off"\nstart_s = 1',
         "fault[1].target = 'act.jet' is not allowed: a fault of this rig: act.jet:off needs "
         "actuators = 'full'"),
        ('target = "can.bus"\nkind = "drop"\nstart_s = 1\nids = [4096]',
         "fault[1].ids = [4096] is not allowed: a list of 1 to 64 integers >= 0 and <= 2047"),
    ],
)  # fmt: skip
def test_a_bad_table_is_refused_in_one_line_naming_table_and_key(
    table: str, message: str, tmp_path: Path
) -> None:
    text = 'duration_s = 10.0\n[[fault]]\ntarget = "fix"\nkind = "off"\nstart_s = 1\n'
    text += "[[fault]]\n" + table + "\n"
    with pytest.raises(ScenarioError) as err:
        load_toml(text, tmp_path)
    line = str(err.value)
    assert "\n" not in line
    assert message in line, line
    assert line.startswith(str(tmp_path / "s.toml") + ": ")


def test_fault_must_be_an_array_of_tables(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"fault\[0\] = 3 is not allowed: a table"):
        load_toml("fault = [3]\n", tmp_path)


@pytest.mark.parametrize(
    ("text", "table"),
    [
        ("imu.yaw:stuck@30+5", {"target": "imu.yaw", "kind": "stuck", "start_s": 30,
                                "duration_s": 5}),
        ("can.babbler:babble@10,id=0", {"target": "can.babbler", "kind": "babble",
                                        "start_s": 10, "id": 0}),
        ("fix:jump@2.5,offset=[1, 0.5]", {"target": "fix", "kind": "jump", "start_s": 2.5,
                                          "offset": [1, 0.5]}),
        ("can.bus:drop@1+2,ids=[0x110, 0x120],probability=0.1",
         {"target": "can.bus", "kind": "drop", "start_s": 1, "duration_s": 2,
          "ids": [0x110, 0x120], "probability": 0.1}),
        ("fix:nan@1,value=inf", {"target": "fix", "kind": "nan", "start_s": 1, "value": "inf"}),
        ("uart.jetson:replay@1,file=runs/a b/run.tlog",
         {"target": "uart.jetson", "kind": "replay", "start_s": 1, "file": "runs/a b/run.tlog"}),
    ],
)  # fmt: skip
def test_the_shorthand_parses_into_a_table(text: str, table: dict[str, object]) -> None:
    assert parse_shorthand(text) == table


@pytest.mark.parametrize(
    "text", ["imu.yaw", "imu.yaw:stuck", "imu.yaw@3", ":stuck@3", "imu.yaw:stuck@x",
             "imu.yaw:stuck@1,value", "imu.yaw:stuck@1+y"],
)  # fmt: skip
def test_a_bad_shorthand_is_refused_naming_the_form(text: str) -> None:
    with pytest.raises(ScenarioError, match=r"TARGET:KIND@START\[\+DURATION\]") as err:
        parse_shorthand(text)
    assert "\n" not in str(err.value)


def test_with_faults_appends_after_the_scenarios_tables(tmp_path: Path) -> None:
    cfg = load_toml(GOOD, tmp_path).with_faults(["depth:off@5+1"])
    assert [f.name for f in cfg.fault] == ["imu.yaw:stuck", "fix:jump", "can.bus:drop",
                                           "depth:off"]  # fmt: skip
    with pytest.raises(ScenarioError) as err:
        cfg.with_faults(["depth:melt@5"])
    assert str(err.value).startswith("--fault: fault[4].kind = 'melt' is not allowed")


def test_set_takes_inline_fault_tables() -> None:
    cfg = SPIRAL.with_overrides(['fault=[{target = "imu.yaw", kind = "off", start_s = 2}]'])
    assert cfg.fault == (FaultSpec("imu.yaw", "off", 2.0),)


def test_the_faults_keys_are_aliases_of_catalogue_entries() -> None:
    cfg = SPIRAL.with_overrides(
        ["faults.can_drop_probability=0.1", "faults.uart_outage=[1.0, 2.5]",
         "faults.stop_after_s=50"]
    )  # fmt: skip
    specs = alias_specs(cfg)
    assert [(s.name, s.origin) for s in specs] == [
        ("can.bus:drop", "faults.can_drop_probability"),
        ("uart.jetson:off", "faults.uart_outage"),
        ("sim.run:abort", "faults.stop_after_s"),
    ]
    assert specs[1].start_s == 1.0 and specs[1].duration_s == 1.5
    assert cfg.fault == ()  # the tables stay the user's


def test_realtime_refuses_a_lockstep_fault_and_takes_a_world_side_one() -> None:
    rt = SPIRAL.with_overrides(["mode=realtime"])
    ok = rt.with_faults(["imu.yaw:stuck@30+5", "uart.jetson:off@10+1", "depth:nan@3"])
    assert len(ok.fault) == 3
    with pytest.raises(ScenarioError) as err:
        rt.with_faults(["can.babbler:babble@10"])
    assert (
        "fault[0].target = 'can.babbler' is not allowed: a fault modelled with mode = "
        "'realtime': can.babbler:babble is lockstep only (use mode = 'lockstep')" in str(err.value)
    )


def test_the_in_process_mode_has_no_faults() -> None:
    with pytest.raises(ScenarioError, match="lockstep and realtime only"):
        SPIRAL.with_overrides(["mode=inprocess"]).with_faults(["fix:off@1"])


def test_run_takes_fault_and_refuses_a_bad_one_with_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    argv = ["run", "spiral", "--out", str(out), "--quiet", "--set", "duration_s=2",
            "--set", "output.mcap=false", "--set", "output.figures=false"]  # fmt: skip
    assert main([*argv, "--fault", "imu.yaw:melt@1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fault[0].kind = 'melt' is not allowed" in err[0]
    assert main([*argv, "--fault", "depth:off@0.5+0.4"]) == 0
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    (rec,) = summary["faults"]
    assert (rec["target"], rec["kind"], rec["origin"]) == ("depth", "off", "fault[0]")
    assert (rec["start_s"], rec["end_s"]) == (0.5, 0.9)
    assert set(rec) >= {"detected", "detected_by", "detect_latency_s", "state_after",
                        "expected", "as_expected"}  # fmt: skip
    assert summary["parameters"]["fault"] == [
        {"target": "depth", "kind": "off", "start_s": 0.5, "duration_s": 0.4}
    ]


def test_params_documents_the_fault_key(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["params"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("fault "))
    assert "[[fault]] tables" in line and "imu.yaw:stuck" in line and "faults --list" in line


def test_the_example_scenario_is_valid_toml_with_fault_tables() -> None:
    root = Path(__file__).resolve().parents[2]
    table = tomllib.loads((root / "scenarios" / "faults.toml").read_text(encoding="utf-8"))
    assert table["fault"]
    assert config.load(str(root / "scenarios" / "faults.toml")).fault
