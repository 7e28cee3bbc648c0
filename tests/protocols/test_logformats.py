"""tlog and candump records, read back by clients the project did not write."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

import protocols
from protocols.can_codec import CanTransmitter, load_database
from protocols.errors import LogFormatError
from protocols.logformats import candump_line, iter_tlog, parse_candump_line, tlog_record
from protocols.mavlink_codec import jetson_encoder, stm32_encoder
from protocols.mavlink_messages import CommandAck, Heartbeat
from protocols.mavlink_world import (
    ReferenceSetpoint,
    StateEstimate,
    local_position_from_estimate,
    position_target_from_reference,
)

DBC_PATH = Path(protocols.__file__).with_name("tasr.dbc")


def test_tlog_record_layout() -> None:
    rec = tlog_record(0x0102030405060708, b"\xfd\x01")
    assert rec == bytes.fromhex("0102030405060708") + b"\xfd\x01"
    with pytest.raises(LogFormatError, match="timestamp"):
        tlog_record(-1, b"\xfd")
    with pytest.raises(LogFormatError, match="empty"):
        tlog_record(0, b"")


def _frames() -> list[tuple[int, bytes]]:
    up, down = jetson_encoder(), stm32_encoder()
    out = []
    for k in range(20):
        t = 1_700_000_000_000_000 + k * 20_000  # µs since the epoch, as ground stations log
        ref = ReferenceSetpoint(
            k * 20_000, 0.1 * k, 0.2, -1.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0
        )
        out.append((t, up.encode(position_target_from_reference(ref, 1, 1), k * 20_000)))
        est = StateEstimate(k * 20_000, 0.1 * k, 0.2, -1.0, 0.3, 0.0, 0.0)
        out.append((t + 5, down.encode(local_position_from_estimate(est), k * 20_000)))
    out.append((t + 9, down.encode(Heartbeat(12, 0, 128, 1, 4), t)))
    out.append((t + 10, down.encode(CommandAck(400, 0, 1, 191), t)))
    return out


def test_iter_tlog_round_trip() -> None:
    frames = _frames()
    data = b"".join(tlog_record(t, f) for t, f in frames)
    assert list(iter_tlog(data)) == frames
    with pytest.raises(LogFormatError, match="truncated"):
        list(iter_tlog(data[:-3]))


def test_mavutil_reads_our_tlog(tmp_path: Path) -> None:
    from pymavlink import mavutil

    frames = _frames()
    path = tmp_path / "run.tlog"
    path.write_bytes(b"".join(tlog_record(t, f) for t, f in frames))
    saved = os.environ.get("MAVLINK20")
    os.environ["MAVLINK20"] = "1"  # mavutil flips this process-wide: restore it after
    try:
        conn = mavutil.mavlink_connection(str(path), dialect="common")
        got = []
        while (m := conn.recv_match()) is not None:
            if m.get_type() != "BAD_DATA":
                got.append((m._timestamp, m.get_type()))
        conn.close()
    finally:
        if saved is None:
            os.environ.pop("MAVLINK20", None)
        else:
            os.environ["MAVLINK20"] = saved
    types = [t for _, t in got]
    assert types.count("SET_POSITION_TARGET_LOCAL_NED") == 20
    assert types.count("LOCAL_POSITION_NED") == 20
    assert types[-2:] == ["HEARTBEAT", "COMMAND_ACK"]
    assert got[0][0] == pytest.approx(frames[0][0] * 1e-6)


def test_candump_line_format() -> None:
    assert candump_line(1_234_567, "can0", 0x123, bytes.fromhex("DEADBEEF")) == (
        "(1.234567) can0 123#DEADBEEF"
    )
    assert candump_line(5, "vcan1", 0x1ABCDEF, b"") == "(0.000005) vcan1 01ABCDEF#"
    for bad in [
        (-1, "can0", 1, b""),
        (0, "", 1, b""),
        (0, "can 0", 1, b""),
        (0, "can0", 0x2000_0000, b""),
        (0, "can0", 1, bytes(9)),
    ]:
        with pytest.raises(LogFormatError):
            candump_line(*bad)


@given(
    st.integers(0, 10**13),
    st.sampled_from(["can0", "vcan0", "slcan3"]),
    st.integers(0, 0x7FF),
    st.binary(max_size=8),
)
def test_candump_round_trip(t_us: int, ch: str, fid: int, data: bytes) -> None:
    assert parse_candump_line(candump_line(t_us, ch, fid, data)) == (t_us, ch, fid, data)


@pytest.mark.parametrize(
    "line",
    [
        "(1.23) can0 123#00",
        "(1.000000) can0 12#00",
        "(1.000000) can0 123#0",
        "(1.000000) can0 800#",
        "(1.000000) can0 123#R",
        "(1.000000) can0 123##0AA",
        "1.000000 can0 123#00",
        "(1.000000) can0 123#001122334455667788",
    ],
)
def test_parse_refuses_malformed_lines(line: str) -> None:
    with pytest.raises(LogFormatError):
        parse_candump_line(line)


def _candump(tmp_path: Path) -> tuple[Path, list[tuple[int, int, bytes]]]:
    tx = CanTransmitter()
    frames: list[tuple[int, int, bytes]] = []
    for k in range(5):
        t = 1_000_000 + k * 20_000
        frames += [(t, fid, d) for fid, d in tx.pwm_frames([1500 + k] * 18)]
        frames.append((t + 100, *tx.frame("IMU_YAW", {"Yaw": 1000 * k, "YawRate": -5})))
        frames.append((t + 200, *tx.frame("DEPTH", [12_345 + k])))
    path = tmp_path / "run.log"
    path.write_text("".join(candump_line(t, "can0", fid, d) + "\n" for t, fid, d in frames))
    return path, frames


def test_python_can_log_reader_reads_our_candump(tmp_path: Path) -> None:
    path, frames = _candump(tmp_path)
    got = [
        (round(m.timestamp * 1e6), m.arbitration_id, bytes(m.data))
        for m in can.LogReader(str(path))
    ]
    assert got == frames


def test_cantools_decode_reads_our_candump(tmp_path: Path) -> None:
    path, frames = _candump(tmp_path)
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line", str(DBC_PATH)],
        stdin=path.open("rb"),
        capture_output=True,
        check=True,
        timeout=60,
    ).stdout.decode()
    lines = out.strip().splitlines()
    assert len(lines) == len(frames)
    assert "PWM_CMD_0(" in lines[0] and "Pulse00: 1500 us" in lines[0]
    assert sum("DEPTH(" in ln and "Depth: 1.2349 m" in ln for ln in lines) == 1
    assert "IMU_YAW(" in lines[5] and "Yaw: 0.0 rad" in lines[5]
    assert load_database().by_name["DEPTH"].frame_id == 0x120
