"""MAV_CMD_INJECT_FAILURE from a ground station (a real pymavlink ``mavutil`` connection)
through the ground-station endpoint of a lockstep and of a real-time run: a catalogue fault
is applied at once and acknowledged ACCEPTED, what the catalogue lacks UNSUPPORTED, as PX4
answers; the command never reaches the STM32."""

from __future__ import annotations

import json
import select
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import State
from hil_bridge import config
from hil_bridge.modes import lockstep, realtime
from tests.hil_bridge.realtime_checks import skip_if_starved

DELIVERY_S = 0.05  # [s] wall time for a datagram on loopback before the run goes on


@dataclass
class Station:
    rig: lockstep.LockstepRig
    conn: Any  # mavutil's udpin connection: the ground station
    states: list[tuple[int, str]]

    def run_for(self, seconds: float) -> None:
        now = self.rig.sched.clock.micros()
        self.rig.sched.run_until(now + round(seconds * 1e6))

    def inject(self, unit: int, failure_type: int, instance: int = 0) -> Any:
        """Send the command, let the run poll it, return the COMMAND_ACK."""
        self.conn.mav.command_long_send(
            1, 1, mavlink2.MAV_CMD_INJECT_FAILURE, 0, unit, failure_type, instance, 0, 0, 0, 0
        )
        time.sleep(DELIVERY_S)
        self.run_for(0.04)  # two Jetson ticks poll the endpoint
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:  # the STM32's own acks (arm, mode) pass too
            ack = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1)
            if ack is not None and ack.command == mavlink2.MAV_CMD_INJECT_FAILURE:
                return ack
        return None


@pytest.fixture
def station() -> Iterator[Station]:
    # mavutil's default dialect: naming one would switch it (process-wide) for every test
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    port = conn.port.getsockname()[1]
    cfg = config.load("spiral").with_overrides(
        ["duration_s=10", "output.mcap=false", f"gcs.url=udpout:127.0.0.1:{port}"]
    )
    rig = lockstep.build(cfg)
    states: list[tuple[int, str]] = []

    def stm32_task(now: int) -> None:
        report = rig.app.tick()
        states.append((report.t_us, report.state.name))
        if report.state is not State.BOOT:
            rig.plant_node.mark_started()

    rig.sched.every(CONTROL_PERIOD_US, rig.plant_node.sample, phase_us=0, priority=0)
    rig.sched.every(CONTROL_PERIOD_US, lambda now: rig.jetson.tick(), phase_us=0, priority=1)
    rig.sched.every(CONTROL_PERIOD_US, stm32_task, phase_us=cfg.link.stm32_phase_us, priority=2)
    s = Station(rig, conn, states)
    try:
        s.run_for(1.0)
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        yield s
    finally:
        assert rig.gcs is not None
        rig.gcs.close()
        conn.close()


def test_a_catalogue_fault_is_accepted_and_applied(station: Station) -> None:
    rig = station.rig
    assert rig.app.state is State.TRACKING
    before = rig.app.rx.counters.frames_ok
    ack = station.inject(mavlink2.FAILURE_UNIT_SENSOR_GPS, mavlink2.FAILURE_TYPE_OFF)
    assert ack is not None
    assert (ack.command, ack.result) == (mavlink2.MAV_CMD_INJECT_FAILURE,
                                         mavlink2.MAV_RESULT_ACCEPTED)  # fmt: skip
    assert ack.target_system == 255 and ack.target_component == 190
    assert rig.gcs is not None and rig.gcs.stats.injections == 1
    assert rig.faults is not None
    (live,) = [f for f in rig.faults.applied if f.origin == "gcs"]
    assert live.spec.name == "fix:off"
    start = live.window.start_us
    station.run_for(1.0)
    # the fix stopped: the firmware saw it go stale, then lost it
    seen = {(d.check, d.subject) for d in rig.app.detections if d.t_us >= start}
    assert ("stale", "fix") in seen and ("lost", "fix") in seen
    assert rig.app.state is State.DEGRADED
    assert rig.app.rx.counters.frames_ok > before  # the reference stream still flows
    (rec,) = rig.faults.records(station.states, rig.faults.firmware_apps())
    assert (rec.origin, rec.target, rec.kind, rec.detected_by) == ("gcs", "fix", "off", "stale")


def test_failure_type_ok_clears_a_live_fault(station: Station) -> None:
    ack = station.inject(mavlink2.FAILURE_UNIT_SENSOR_MAG, mavlink2.FAILURE_TYPE_STUCK)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    station.run_for(0.1)
    ack = station.inject(mavlink2.FAILURE_UNIT_SENSOR_MAG, mavlink2.FAILURE_TYPE_OK)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    assert station.rig.faults is not None
    (live,) = [f for f in station.rig.faults.applied if f.origin == "gcs"]
    assert live.spec.name == "imu.yaw:stuck"
    assert live.window.end_us is not None and live.window.end_us > live.window.start_us


@pytest.mark.parametrize(
    ("unit", "failure_type", "result"),
    [
        (mavlink2.FAILURE_UNIT_SENSOR_AIRSPEED, mavlink2.FAILURE_TYPE_OFF,
         mavlink2.MAV_RESULT_UNSUPPORTED),  # no airspeed sensor on this robot
        (mavlink2.FAILURE_UNIT_SYSTEM_RC_SIGNAL, mavlink2.FAILURE_TYPE_OK,
         mavlink2.MAV_RESULT_UNSUPPORTED),
        (mavlink2.FAILURE_UNIT_SENSOR_BARO, mavlink2.FAILURE_TYPE_DELAYED,
         mavlink2.MAV_RESULT_ACCEPTED),  # the depth sensor
        (mavlink2.FAILURE_UNIT_SYSTEM_MOTOR, mavlink2.FAILURE_TYPE_OFF,
         mavlink2.MAV_RESULT_DENIED),  # a jet, but the rig has ideal actuators
    ],
)  # fmt: skip
def test_each_unit_is_answered_as_px4_does(
    station: Station, unit: int, failure_type: int, result: int
) -> None:
    commands = station.rig.app.counters.commands  # the Jetson's arm and mode
    ack = station.inject(unit, failure_type)
    assert ack is not None and ack.result == result
    assert station.rig.app.counters.commands == commands  # the STM32 never saw it


# --- real time: the ground station in its own process (mavutil switches MAVLink versions
# through os.environ), the endpoint in the world process ---------------------------------------

REALTIME_GCS = r"""
import json, os, sys, time
os.environ["MAVLINK20"] = "1"  # before mavutil is imported
from pymavlink import mavutil

m = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
print("PORT", m.port.getsockname()[1], flush=True)
mav = mavutil.mavlink
deadline = time.monotonic() + float(sys.argv[1])
out = {}
while time.monotonic() < deadline and "armed" not in out:  # the firmware tracks: inject
    msg = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
    if msg is not None and msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED:
        out["armed"] = True
m.mav.command_long_send(1, 1, mav.MAV_CMD_INJECT_FAILURE, 0, mav.FAILURE_UNIT_SENSOR_BARO,
                        mav.FAILURE_TYPE_OFF, 0, 0, 0, 0, 0)
while time.monotonic() < deadline and "result" not in out:
    ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
    if ack is not None and ack.command == mav.MAV_CMD_INJECT_FAILURE:
        out["result"] = ack.result
print("RESULT", json.dumps(out), flush=True)
"""


def _line(proc: subprocess.Popen[str], prefix: str, timeout_s: float) -> str:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    assert ready, f"the ground station printed no {prefix} line within {timeout_s} s"
    line = proc.stdout.readline()
    assert line.startswith(prefix), line
    return line[len(prefix) :].strip()


@pytest.mark.realtime
@pytest.mark.slow
def test_inject_failure_in_a_real_time_run(tmp_path: Path) -> None:
    script = tmp_path / "gcs.py"
    script.write_text(REALTIME_GCS, encoding="utf-8")
    proc = subprocess.Popen([sys.executable, str(script), "40"], stdout=subprocess.PIPE, text=True)
    try:
        port = int(_line(proc, "PORT", 30.0))
        cfg = config.load("spiral").with_overrides(
            # a loaded machine may take seconds to start both processes: the run outlasts it
            [
                "mode=realtime",
                "duration_s=8",
                f'gcs.url="udpout:127.0.0.1:{port}"',
                "output.mcap=false",
                "output.figures=false",
            ]
        )
        rr = realtime.run(cfg)
        result = json.loads(_line(proc, "RESULT", 30.0))
    finally:
        proc.kill()
        proc.wait(5)
    skip_if_starved(rr.run.summary.as_dict())  # the firmware's reaction needs its ticks
    assert result == {"armed": True, "result": mavlink2.MAV_RESULT_ACCEPTED}
    (rec,) = rr.run.summary.faults
    assert (rec.origin, rec.target, rec.kind) == ("gcs", "depth", "off")
    assert rec.detected and rec.detected_by == "stale", rec
    assert rec.state_after == "DEGRADED"
