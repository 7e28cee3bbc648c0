"""MAVLink tlog and candump writers (record formats from protocols.logformats)."""

from __future__ import annotations

import struct
from pathlib import Path

import can

from hil_bridge.recording import CandumpWriter, TlogWriter
from protocols import logformats


def heartbeat_frames(n: int) -> list[bytes]:
    from pymavlink.dialects.v20 import common

    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    return [mav.heartbeat_encode(2, 3, 0, i, 4).pack(mav) for i in range(n)]


def test_tlog_records_are_big_endian_time_plus_frame(tmp_path: Path) -> None:
    from pymavlink.dialects.v20 import common

    frames = heartbeat_frames(5)
    path = tmp_path / "run.tlog"
    with TlogWriter(path) as tlog:
        for k, frame in enumerate(frames):
            tlog.write(1_000_000 + k * 20_000, frame)
    assert tlog.records == 5
    data = path.read_bytes()
    assert data == b"".join(
        logformats.tlog_record(1_000_000 + k * 20_000, f) for k, f in enumerate(frames)
    )
    parser = common.MAVLink(None)
    pos = 0
    for k, frame in enumerate(frames):
        (t_us,) = struct.unpack_from(">Q", data, pos)
        assert t_us == 1_000_000 + k * 20_000
        body = data[pos + 8 : pos + 8 + len(frame)]
        msg = parser.parse_char(body)
        assert msg is not None and msg.get_type() == "HEARTBEAT" and msg.custom_mode == k
        pos += 8 + len(frame)
    assert pos == len(data)


def test_candump_log_reads_back_with_python_can(tmp_path: Path) -> None:
    frames = [(0, 0x120, b"\x01\x02"), (20_000, 0x7FF, b""), (1_234_567, 0x005, bytes(range(8)))]
    path = tmp_path / "run.log"
    with CandumpWriter(path, channel="can1") as dump:
        for t_us, can_id, data in frames:
            dump.write(t_us, can_id, data)
    assert dump.lines == 3
    lines = path.read_text().splitlines()
    assert lines[0] == logformats.candump_line(0, "can1", 0x120, b"\x01\x02")
    got = list(can.LogReader(str(path)))
    assert [(round(m.timestamp * 1e6), m.arbitration_id, bytes(m.data)) for m in got] == frames
    assert all(m.channel == "can1" for m in got)
