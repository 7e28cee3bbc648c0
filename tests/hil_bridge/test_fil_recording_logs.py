"""The companion logs of a lockstep run open in the stock tools: pymavlink's mavutil
reads the tlog, ``cantools decode`` and ``can.LogReader`` read the candump log."""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import can
import pytest

from hil_bridge import config
from hil_bridge.commands.replay import mavlink_frames
from hil_bridge.modes import lockstep
from hil_bridge.recording import read_messages

REPO_ROOT = Path(__file__).resolve().parents[2]
DBC = REPO_ROOT / "protocols" / "tasr.dbc"

# mavutil flips os.environ process-wide on the first MAVLink 2 byte: a child process
MAVUTIL_COUNT = """
import json, sys
from pymavlink import mavutil
m = mavutil.mavlink_connection(sys.argv[1])
counts = {}
while True:
    msg = m.recv_match()
    if msg is None:
        break
    counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
print(json.dumps(counts))
"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("logs")
    scn = config.load("spiral").with_overrides(("duration_s=3",))
    lockstep.run(scn, None, out)
    return out


def test_mavutil_reads_the_tlog(run_dir: Path) -> None:
    env = {**os.environ, "MAVLINK20": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", MAVUTIL_COUNT, str(run_dir / "run.tlog")],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        check=True,
    )
    counts = json.loads(proc.stdout)
    for name in (
        "SET_POSITION_TARGET_LOCAL_NED",
        "VISION_POSITION_ESTIMATE",
        "HEARTBEAT",
        "ATTITUDE",
    ):
        assert counts.get(name, 0) > 0, (name, counts)
    # every reference frame the STM32 read (ideal links: all passed its receiver) is logged
    uart_in = b"".join(
        bytes.fromhex(m["uart_in"])
        for _, _, m in read_messages(run_dir / "run.mcap", ["/stm32/io"])
    )
    # a frame whose tail had not arrived by the last tick was never parsed: not logged
    read = Counter(name for name, frame in mavlink_frames(uart_in) if _complete(frame))
    assert counts["SET_POSITION_TARGET_LOCAL_NED"] == read["SET_POSITION_TARGET_LOCAL_NED"] > 100


def _complete(frame: bytes) -> bool:
    """All of a MAVLink 2 frame's bytes are there (10 B header, payload, 2 B CRC, signature)."""
    signature = 13 if len(frame) > 2 and frame[2] & 0x01 else 0
    return len(frame) >= 10 and len(frame) == 10 + frame[1] + 2 + signature


def test_cantools_decodes_the_candump_log(run_dir: Path) -> None:
    with open(run_dir / "run.log", "rb") as log:
        proc = subprocess.run(
            [sys.executable, "-m", "cantools", "decode", "--single-line", str(DBC)],
            stdin=log,
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        )
    lines = proc.stdout.splitlines()
    names = Counter(line.split(" :: ")[1].split("(")[0] for line in lines if " :: " in line)
    for name in ("PWM_CMD_0", "IMU_YAW", "DEPTH"):
        assert names[name] > 100, (name, names)
    assert not [line for line in lines if "Unknown frame id" in line]
    assert sum(names.values()) == len(lines)  # every frame of the log decoded


def test_log_reader_sees_the_recorded_frames(run_dir: Path) -> None:
    logged = [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(run_dir / "run.log"))]
    recorded = [
        (f["arbitration_id"], base64.b64decode(f["data"]))
        for _, _, m in read_messages(run_dir / "run.mcap", ["/can/frames"])
        for f in m["frames"]
    ]
    assert logged == recorded
    assert len(logged) > 1000
