"""The built-in scenarios that show link-budget violations, and fatal timing checks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil_bridge.cli import main


def _run(tmp_path: Path, name: str, *sets: str) -> tuple[int, dict[str, object], str]:
    args = ["run", name, "--out", str(tmp_path), "--quiet", "--set", "output.figures=false"]
    for s in sets:
        args += ["--set", s]
    code = main(args)
    return code, json.loads((tmp_path / "summary.json").read_text()), ""


def test_uart_57600_full_telemetry_is_over_budget_and_fatal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, s, _ = _run(tmp_path, "uart57600_full", "duration_s=3")
    assert code == 3
    assert "fatal timing violation: budget" in capsys.readouterr().err
    uart = s["timing"]["uart"]  # type: ignore[index]
    assert uart["stm32_to_jetson"]["schedule_fits"] is False
    assert "SYS_STATUS" in uart["stm32_to_jetson"]["does_not_fit"]
    assert uart["jetson_to_stm32"]["budget_bytes_per_tick"] == 115
    assert uart["stm32_to_jetson"]["over_budget_ticks"] > 0
    assert (tmp_path / "run.mcap").stat().st_size > 0  # outputs written before the exit


def test_can_125k_with_extra_traffic_overloads_the_bus(tmp_path: Path) -> None:
    code, s, _ = _run(tmp_path, "can125k_extra", "duration_s=5")
    assert code == 3
    t = s["timing"]  # type: ignore[index]
    assert t["can"]["max_load"] > 1.0
    assert "PWM_CMD_0" in t["can"]["does_not_fit"]
    assert t["deadline"]["pwm_deadline_misses"] > 0
    assert s["firmware_state"]["final"] == "FAILSAFE"  # type: ignore[index]


def test_violation_without_fatal_exits_zero(tmp_path: Path) -> None:
    code, s, _ = _run(tmp_path, "uart57600_full", "duration_s=1", "timing.fatal=[]")
    assert code == 0
    assert s["timing"]["violations"]["budget"] > 0  # type: ignore[index]


def test_unknown_timing_check_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(
            [
                "run",
                "spiral",
                "--set",
                "timing.fatal=['latency']",
                "--out",
                str(tmp_path),
                "--quiet",
            ]
        )
        == 2
    )
    assert "timing.fatal" in capsys.readouterr().err
