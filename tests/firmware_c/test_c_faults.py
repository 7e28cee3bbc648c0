"""The fault catalogue with firmware = "c": the same detections, states and ticks as "fixed".

Every sensor entry of the catalogue (the position fix, the IMU yaw, the depth, the DVL:
off, stuck, noise, bias, drift, jump, slow, delayed, intermittent, NaN), injected into the
3 s lockstep spiral the catalogue test runs it in, once with the Python fixed-point app and
once with the C app: the detections of every firmware app of the run (time, check,
subject, state after the reaction), the firmware state of every tick and the run's fault
record must be identical. A few entries beyond the sensors (a reset, an overrun, a
spoofed PWM frame, a babbling node) are run as well: they take paths the sensors do not
(a fresh firmware on the same HAL, the stretched clock, the CAN receive rules).
"""

from __future__ import annotations

import ctypes
from typing import Any

import pytest

from hil_bridge import config
from hil_bridge.faults.catalogue import CATALOGUE
from hil_bridge.faults.model import Entry
from hil_bridge.modes import lockstep

SENSOR_TARGETS = ("fix", "imu.yaw", "depth", "dvl")
OTHER_ENTRIES = ("stm32:brownout", "stm32:overrun", "stm32:hang", "can.pwm:spoof",
                 "can.babbler:babble", "can.yaw:spoof", "act.node:off")  # fmt: skip
RUN = ["duration_s=3", "output.mcap=false", "output.figures=false"]
START_S = 1.0  # [s] the fault's start, as in the catalogue test

ENTRIES = [e for e in CATALOGUE if e.target in SENSOR_TARGETS or e.name in OTHER_ENTRIES]


def _run(entry: Entry, firmware: str) -> dict[str, Any]:
    cfg = config.load("spiral").with_overrides(
        [*RUN, *(f"{k}={v}" for k, v in entry.requires), f"firmware={firmware}"]
    )
    table: dict[str, object] = {"target": entry.target, "kind": entry.kind, "start_s": START_S}
    if entry.duration != "forbidden" and entry.test_duration_s is not None:
        table["duration_s"] = entry.test_duration_s
    res = lockstep.run(config.replace_values(cfg, fault=[table]))
    rig = res.rig
    assert rig.faults is not None
    apps = rig.faults.firmware_apps()
    return {
        "detections": [
            (d.t_us, d.check, d.subject, d.state.name) for a in apps for d in a.detections
        ],
        "states": [(r.t_us, r.state.name) for r in rig.reports],
        "record": res.run.summary.faults,
        "apps": [type(a).__name__ for a in apps],
    }


def test_the_catalogue_has_the_sensor_entries() -> None:
    assert len([e for e in ENTRIES if e.target in SENSOR_TARGETS]) == 40  # 4 sensors × 10


@pytest.mark.parametrize("entry", ENTRIES, ids=lambda e: e.name)
def test_entry_gives_the_same_detections_in_c(clib: ctypes.CDLL, entry: Entry) -> None:
    fixed, c = _run(entry, "fixed"), _run(entry, "c")
    assert set(fixed["apps"]) == {"FirmwareApp"} and set(c["apps"]) == {"CFirmwareApp"}
    assert c["detections"] == fixed["detections"]
    assert c["states"] == fixed["states"]
    assert c["record"] == fixed["record"]
