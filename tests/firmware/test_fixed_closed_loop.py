"""The fixed-point firmware in the closed loop: RMS against the float model, registry, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.qformats import Sat
from hil_bridge import assembly, config
from hil_bridge.cli import main
from hil_bridge.commands.vectors import trace_run
from hil_bridge.errors import ScenarioError
from hil_bridge.modes import inprocess

pytestmark = pytest.mark.slow  # the paper's whole runs through the fixed-point law

AXES = ("x", "y", "z", "theta")
FLOOR = {"x": 1e-3, "y": 1e-3, "z": 1e-3, "theta": 1e-3}  # [m, m, m, rad]


def _scn(name: str, *overrides: str) -> config.Config:
    return config.load(name).with_overrides(["beta=5", "output.figures=false", *overrides])


@pytest.mark.parametrize(
    ("name", "kind"),
    [
        ("spiral", "tds-leso-bsc"),
        ("raster", "tds-leso-bsc"),
        ("spiral", "bsc"),
        ("raster", "bsc"),
    ],
)
def test_settled_rms_matches_the_float_model(name: str, kind: str) -> None:
    ref = inprocess.run(_scn(name, f"controller={kind}", "firmware=float")).summary.as_dict()
    fix = inprocess.run(_scn(name, f"controller={kind}", "firmware=fixed")).summary.as_dict()
    assert fix["firmware"] == "fixed"
    for axis in AXES:
        want = ref["rms_settled"][axis]
        got = fix["rms_settled"][axis]
        assert abs(got - want) <= max(0.1 * want, FLOOR[axis]), (axis, got, want)


@pytest.mark.parametrize(("name", "kind"), [("raster", "tds-leso-bsc"), ("raster", "bsc")])
def test_no_q_format_clamps_on_the_paper_s_runs(name: str, kind: str) -> None:
    fw = trace_run(_scn(name, f"controller={kind}", "firmware=fixed"))
    sat = fw.saturations
    actuator = {"TAU_U", "TAU_W", "TAU_R"}
    assert {k: v for k, v in sat.items() if k not in actuator and v} == {}
    assert sat["TAU_U"] + sat["TAU_W"] > 0  # the start-up transient does saturate τ
    assert fw.state.sat[Sat.INPUT] == 0


def test_the_registry_builds_the_fixed_control_law_for_ideal_actuators() -> None:
    fw = assembly.make_control_law(_scn("spiral", "firmware=fixed", "actuators=ideal"))
    assert type(fw) is FixedControlLaw


def test_vectors_refuse_the_full_actuator_chain() -> None:
    with pytest.raises(ScenarioError, match="actuators"):
        trace_run(_scn("spiral", "firmware=fixed", "actuators=full"))


def test_run_command_with_the_fixed_firmware(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    code = main(
        ["run", "spiral", "--set", "firmware=fixed", "--set", "duration_s=4", "--set",
         "output.figures=false", "--out", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["firmware"] == "fixed"
    assert summary["ticks"] == 200
    assert "wall time" in capsys.readouterr().out
