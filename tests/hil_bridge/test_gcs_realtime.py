"""A pymavlink ground station (in its own process: mavutil flips MAVLink versions through
os.environ) against the Jetson's endpoint of a real-time run, loopback only."""

from __future__ import annotations

import json
import select
import subprocess
import sys
from pathlib import Path

import pytest

from hil_bridge import config
from hil_bridge.modes import realtime
from protocols.mavlink_codec import DEFAULT_SIGNING_KEY
from tests.hil_bridge.realtime_checks import skip_if_starved

pytestmark = [pytest.mark.realtime, pytest.mark.slow]

GCS_SCRIPT = r"""
import json, os, sys, time
os.environ["MAVLINK20"] = "1"  # before mavutil is imported
from pymavlink import mavutil

key = bytes.fromhex(sys.argv[1])
deadline = time.monotonic() + float(sys.argv[2])
m = mavutil.mavlink_connection(
    "udpin:127.0.0.1:0", dialect="common", source_system=255, source_component=190
)
print("PORT", m.port.getsockname()[1], flush=True)
mav = mavutil.mavlink
seen = {}
status = []

def until(pred, timeout):
    end = min(deadline, time.monotonic() + timeout)
    while time.monotonic() < end:
        msg = m.recv_match(blocking=True, timeout=0.05)
        if msg is None or (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1):
            continue
        seen[msg.get_type()] = seen.get(msg.get_type(), 0) + 1
        if msg.get_type() == "SYS_STATUS":
            status.append(msg.errors_comm)
        if pred(msg):
            return True
    return False

def heartbeat(want_armed):
    flag = mav.MAV_MODE_FLAG_SAFETY_ARMED
    return lambda msg: msg.get_type() == "HEARTBEAT" and bool(msg.base_mode & flag) == want_armed

def arm(value):
    m.mav.command_long_send(
        1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0 if value else 0.0, 0, 0, 0, 0, 0, 0
    )

out = {"armed_at_start": until(heartbeat(True), 30.0)}
out["telemetry"] = until(lambda msg: {"ATTITUDE", "SYS_STATUS"} <= set(seen), 2.0)
base = status[-1] if status else 0
arm(False)  # unsigned: the STM32 must refuse it and count it (SYS_STATUS.errors_comm)
out["unsigned_counted"] = until(lambda msg: bool(status) and status[-1] > base, 2.0)
out["disarmed_by_unsigned"] = until(heartbeat(False), 0.3)
m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda mav_, msg_id: True)
arm(False)
out["disarmed_by_signed"] = until(heartbeat(False), 2.0)
arm(True)
out["rearmed_by_signed"] = until(heartbeat(True), 2.0)
out["seen"] = seen
print("RESULT", json.dumps(out), flush=True)
"""


def _line(proc: subprocess.Popen[str], prefix: str, timeout_s: float) -> str:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    assert ready, f"the ground station printed no {prefix} line within {timeout_s} s"
    line = proc.stdout.readline()
    assert line.startswith(prefix), line
    return line[len(prefix) :].strip()


def test_ground_station_sees_telemetry_and_only_signed_commands_act(tmp_path: Path) -> None:
    script = tmp_path / "gcs.py"
    script.write_text(GCS_SCRIPT)
    proc = subprocess.Popen(
        [sys.executable, str(script), DEFAULT_SIGNING_KEY.hex(), "40"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        port = int(_line(proc, "PORT", 30.0))
        scn = config.load("spiral").with_overrides(
            [
                "mode=realtime",
                # the script's steps take ~2 s once the firmware arms; a loaded machine may
                # take seconds to start both processes: the run outlasts both
                "duration_s=10",
                f'gcs.url="udpout:127.0.0.1:{port}"',
                "link.telemetry=full",  # 50 Hz heartbeats: state changes show within 20 ms
                "link.uart.baud=460800",  # the full profile does not fit 115200
            ]
        )
        rr = realtime.run(scn)
        result = json.loads(_line(proc, "RESULT", 30.0))
    finally:
        proc.kill()
        proc.wait(5)
    skip_if_starved(rr.run.summary.as_dict())  # signed commands act at the firmware's ticks
    assert result["armed_at_start"]
    assert result["telemetry"]
    assert result["seen"]["HEARTBEAT"] > 5 and result["seen"]["ATTITUDE"] > 5
    assert result["unsigned_counted"]
    assert not result["disarmed_by_unsigned"]
    assert result["disarmed_by_signed"]
    assert result["rearmed_by_signed"]
    links = rr.run.summary.as_dict()["realtime"]["links"]
    assert links["stm32_mavlink_receiver"]["unsigned"] == 1
    assert links["gcs"]["bytes_in"] > 0 and links["gcs"]["bytes_out"] > 0
    summary = rr.run.summary.as_dict()
    # on failure, what the run measured: the firmware's states, stale inputs, the host
    seen_by_run = {
        "firmware_state": summary["firmware_state"],
        "stale": {k: v["stale_ticks"] for k, v in summary["timing"]["freshness"].items()},
        "host": summary["realtime"]["timing"]["host"],
        "gcs_result": result,
    }
    assert summary["firmware_state"]["final"] == "TRACKING", seen_by_run
