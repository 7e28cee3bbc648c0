"""firmware = "c" in the loop: the whole spiral gives the fixed firmware's outputs, byte for byte.

In process the C law runs (ideal actuators, and the full chain with the allocation's
reversal hold); in lockstep and in replay the whole STM32 app runs in C (state machine,
fault detection, MAVLink and CAN glue, telemetry, the law). Over the emulated links
summary.json is identical apart from the firmware's name and timeseries.npz is identical,
with ideal actuators and with the full chain; the 100 s main-job recording made with
firmware = fixed (5000 ticks) replays through the C app with every UART byte, CAN frame
and PWM pulse equal.
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path
from typing import Any

import pytest

from firmware_py.stm32.c_app import CFirmwareApp
from firmware_py.stm32.c_law import CControlChain, CControlLaw
from hil_bridge import assembly, config
from hil_bridge.cli import main
from hil_bridge.commands.replay import replay
from hil_bridge.ports.taps import ReplayHal

pytestmark = pytest.mark.slow  # whole runs with the C and the Python firmware

QUIET = ["--quiet", "--set", "output.figures=false"]


def _run(out: Path, *sets: str, mcap: bool = False) -> dict[str, Any]:
    argv = ["run", "spiral", "--out", str(out), *QUIET]
    for s in sets:
        argv += ["--set", s]
    if not mcap:
        argv += ["--set", "output.mcap=false"]
    assert main(argv) == 0
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


def _same_but_firmware(fixed: dict[str, Any], c: dict[str, Any]) -> None:
    assert (fixed["firmware"], c["firmware"]) == ("fixed", "c")
    assert (fixed["parameters"]["firmware"], c["parameters"]["firmware"]) == ("fixed", "c")
    for s in (fixed, c):
        del s["firmware"], s["parameters"]["firmware"]
    assert fixed == c


@pytest.mark.parametrize("actuators", ["ideal", "full"])
def test_inprocess_spiral_is_identical(clib: ctypes.CDLL, tmp_path: Path, actuators: str) -> None:
    sets = ("mode=inprocess", f"actuators={actuators}")
    fixed = _run(tmp_path / "fixed", *sets, "firmware=fixed")
    c = _run(tmp_path / "c", *sets, "firmware=c")
    assert fixed["ticks"] == 5000
    if actuators == "full":
        assert fixed["allocation"]["ticks_reduced"] > 0  # the chain was exercised
    _same_but_firmware(fixed, c)
    npz = [(tmp_path / fw / "timeseries.npz").read_bytes() for fw in ("fixed", "c")]
    assert npz[0] == npz[1]


@pytest.fixture(scope="module")
def lockstep_fixed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The main job (lockstep spiral, 100 s) with firmware = fixed, recorded."""
    out = tmp_path_factory.mktemp("main-job-fixed")
    _run(out, "firmware=fixed", mcap=True)
    return out


@pytest.mark.slow
def test_lockstep_spiral_is_identical(
    clib: ctypes.CDLL, lockstep_fixed: Path, tmp_path: Path
) -> None:
    fixed = json.loads((lockstep_fixed / "summary.json").read_text())
    c = _run(tmp_path, "firmware=c")  # not recorded: the recording changes no figure
    assert fixed["mode"] == "lockstep" and fixed["firmware_state"]["final"] == "TRACKING"
    assert (fixed["parameters"].pop("output.mcap"), c["parameters"].pop("output.mcap")) == (
        True,
        False,
    )
    _same_but_firmware(fixed, c)
    assert (lockstep_fixed / "timeseries.npz").read_bytes() == (
        tmp_path / "timeseries.npz"
    ).read_bytes()


@pytest.mark.slow
def test_lockstep_full_chain_spiral_is_identical(clib: ctypes.CDLL, tmp_path: Path) -> None:
    # the C app's laws mirrored for the allocation section (LawLog watches its factory)
    fixed = _run(tmp_path / "fixed", "actuators=full", "firmware=fixed")
    c = _run(tmp_path / "c", "actuators=full", "firmware=c")
    assert fixed["ticks"] == 5000 and fixed["allocation"]["ticks_reduced"] > 0
    _same_but_firmware(fixed, c)
    npz = [(tmp_path / fw / "timeseries.npz").read_bytes() for fw in ("fixed", "c")]
    assert npz[0] == npz[1]


def test_firmware_c_builds_the_c_app(clib: ctypes.CDLL) -> None:
    cfg = config.load("spiral").with_overrides(["firmware=c"])
    hal = ReplayHal().hal
    app = assembly.build_firmware(cfg, hal)  # what every mode and replay build
    assert isinstance(app, CFirmwareApp)
    assert isinstance(app.control_factory(), CControlLaw)
    full = assembly.build_firmware(cfg.with_overrides(["actuators=full"]), ReplayHal().hal)
    assert isinstance(full.control_factory(), CControlChain)


@pytest.mark.slow
def test_main_job_recording_replays_through_c(clib: ctypes.CDLL, lockstep_fixed: Path) -> None:
    res = replay(lockstep_fixed / "run.mcap", ["firmware=c"])  # the whole app in C
    assert res.ticks == 5000
    assert res.identical and res.differing_ticks == 0 and res.first is None
    changed = replay(lockstep_fixed / "run.mcap", ["firmware=c", "controller=leso-bsc"])
    assert changed.differing_ticks > 4000  # the comparison sees a changed firmware
