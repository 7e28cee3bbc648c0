"""Sensor resolution against the CAN frames' LSBs: ``sensors.*_quantization_*`` is honoured
in every mode; a value the frame cannot carry is refused in the modes with links, naming
the LSB; 0 (an ideal sensor) is rounded by the frame; the 0.1 mm depth LSB keeps τw from
chattering."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hil_bridge import config
from hil_bridge.errors import ScenarioError
from hil_bridge.modes import lockstep

pytestmark = pytest.mark.slow  # runs at each wire resolution

KEYS_AND_LSB = [
    ("sensors.depth_quantization_m", "DEPTH.Depth", 1e-4),
    ("sensors.yaw_quantization_rad", "IMU_YAW.Yaw", 1e-4),
    ("sensors.yaw_rate_quantization_rad_s", "IMU_YAW.YawRate", 1e-4),
    ("sensors.dvl_quantization_m_s", "DVL_VEL.Surge", 1e-4),
]


def _cfg(*overrides: str) -> config.Config:
    return config.load("spiral").with_overrides(
        ("output.mcap=false", "output.figures=false", *overrides)
    )


@pytest.mark.parametrize(("key", "signal", "lsb"), KEYS_AND_LSB)
@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
@pytest.mark.parametrize("factor", [0.5, 1.5, 2.25])
def test_a_resolution_the_frame_cannot_carry_is_refused_naming_the_lsb(
    key: str, signal: str, lsb: float, mode: str, factor: float
) -> None:
    with pytest.raises(ScenarioError, match=rf"{signal} LSB {lsb:g}") as err:
        _cfg(f"mode={mode}", f"{key}={factor * lsb!r}")
    assert err.value.key == key and "\n" not in str(err.value)


@pytest.mark.parametrize(("key", "signal", "lsb"), KEYS_AND_LSB)
def test_zero_and_whole_multiples_are_accepted_and_no_wire_takes_any(
    key: str, signal: str, lsb: float
) -> None:
    for value in (0.0, lsb, 3 * lsb, 20 * lsb):
        assert _cfg(f"{key}={value!r}") is not None
    assert _cfg("mode=inprocess", f"{key}={0.5 * lsb!r}") is not None  # no frame in-process


def test_the_command_line_refuses_it_in_one_line() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "hil_bridge", "run", "spiral", "--set",
         "sensors.depth_quantization_m=0.00015", "--set", "duration_s=0.2", "--quiet"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "DEPTH.Depth LSB 0.0001 m" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def _depth_values(res: lockstep.LockstepResult) -> list[float]:
    return [r.measurement.z for r in res.rig.reports if r.measurement is not None]


def test_a_coarse_depth_resolution_quantizes_the_firmware_reading() -> None:
    res = lockstep.run(_cfg("duration_s=2", "sensors.depth_quantization_m=0.002"))
    zs = _depth_values(res)
    assert len(zs) > 90
    assert all(abs(z / 0.002 - round(z / 0.002)) < 1e-6 for z in zs)  # the sensor's 2 mm


def test_an_ideal_depth_sensor_is_rounded_to_the_frame_lsb() -> None:
    res = lockstep.run(_cfg("duration_s=2", "sensors.depth_quantization_m=0"))
    zs = _depth_values(res)
    assert all(abs(z / 1e-4 - round(z / 1e-4)) < 1e-6 for z in zs)  # the frame's 0.1 mm
    assert not all(abs(z / 1e-3 - round(z / 1e-3)) < 1e-6 for z in zs)  # not the old 1 mm


def _tau_w_chatter(*overrides: str) -> float:
    """τw's tick-to-tick std [N] over the settled part of a 30 s lockstep spiral."""
    ts = lockstep.run(_cfg("duration_s=30", *overrides)).run.series
    t, tau_w = ts.col("t_s")[: ts.rows], ts.col("tau_w")[: ts.rows]
    return float(np.diff(tau_w)[t[1:] >= 20.0].std())


def test_the_fine_depth_lsb_keeps_tau_w_from_chattering() -> None:
    fine, coarse = _tau_w_chatter(), _tau_w_chatter("sensors.depth_quantization_m=0.001")
    assert fine < 0.03  # [N] measured 0.014
    assert coarse > 0.1  # [N] measured 0.15: the old 1 mm frame
