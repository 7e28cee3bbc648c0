"""Log record formats as bytes and strings: MAVLink tlog and candump ``.log`` (no file I/O).

- tlog: each record is an 8-byte big-endian timestamp [µs] followed by one raw MAVLink
  frame, as ground stations and ``pymavlink.mavutil`` read them.
- candump ``-l`` log line: ``(1.234567) can0 123#DEADBEEF`` — timestamp [s] with six
  decimals, channel, identifier in hex (3 digits standard, 8 digits extended), ``#``, the
  payload in upper-case hex. Read by ``can.LogReader`` and ``cantools decode``.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterator

from protocols.errors import LogFormatError

TLOG_STAMP = struct.Struct(">Q")  # [µs] big-endian uint64
MAX_STD_ID = 0x7FF
MAX_EXT_ID = 0x1FFF_FFFF
MAX_CAN_DLC = 8  # [B]
_CANDUMP_RE = re.compile(
    r"^\((\d+)\.(\d{6})\)\s+(\S+)\s+([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#([0-9A-Fa-f]*)$"
)
_MAV2_MAGIC = 0xFD
_MAV1_MAGIC = 0xFE


def tlog_record(t_us: int, frame: bytes) -> bytes:
    """One tlog record: 8-byte big-endian ``t_us`` then the raw frame."""
    if not 0 <= t_us <= 0xFFFF_FFFF_FFFF_FFFF:
        raise LogFormatError(f"tlog timestamp {t_us} µs is not allowed: 0..2^64-1")
    if not frame:
        raise LogFormatError("tlog frame is empty: one raw MAVLink frame is required")
    return TLOG_STAMP.pack(t_us) + bytes(frame)


def iter_tlog(data: bytes) -> Iterator[tuple[int, bytes]]:
    """(t_us, frame) of each record of a tlog held in memory (frames sized by their header)."""
    pos, n = 0, len(data)
    while pos < n:
        if n - pos < TLOG_STAMP.size + 3:
            raise LogFormatError(f"tlog truncated at byte {pos}: record header incomplete")
        (t_us,) = TLOG_STAMP.unpack_from(data, pos)
        start = pos + TLOG_STAMP.size
        magic, plen = data[start], data[start + 1]
        if magic == _MAV2_MAGIC:
            signed = data[start + 2] & 0x01
            size = 10 + plen + 2 + (13 if signed else 0)
        elif magic == _MAV1_MAGIC:
            size = 6 + plen + 2
        else:
            raise LogFormatError(
                f"tlog record at byte {pos}: frame starts with 0x{magic:02X}, not a MAVLink magic"
            )
        if start + size > n:
            raise LogFormatError(f"tlog truncated at byte {pos}: frame of {size} B incomplete")
        yield t_us, bytes(data[start : start + size])
        pos = start + size


def candump_line(t_us: int, channel: str, arbitration_id: int, data: bytes) -> str:
    """One candump ``-l`` line (no trailing newline); ids above 0x7FF are written extended."""
    if t_us < 0:
        raise LogFormatError(f"candump timestamp {t_us} µs is not allowed: must be ≥ 0")
    if not channel or any(c.isspace() for c in channel):
        raise LogFormatError(f"candump channel {channel!r} is not allowed: a name, no spaces")
    if not 0 <= arbitration_id <= MAX_EXT_ID:
        raise LogFormatError(
            f"CAN id 0x{arbitration_id:X} is not allowed: 0..0x7FF (or 0..0x1FFFFFFF extended)"
        )
    if len(data) > MAX_CAN_DLC:
        raise LogFormatError(f"CAN payload of {len(data)} B is not allowed: 0..8 B")
    ident = f"{arbitration_id:03X}" if arbitration_id <= MAX_STD_ID else f"{arbitration_id:08X}"
    stamp = f"{t_us // 1_000_000}.{t_us % 1_000_000:06d}"
    return f"({stamp}) {channel} {ident}#{bytes(data).hex().upper()}"


def parse_candump_line(line: str) -> tuple[int, str, int, bytes]:
    """(t_us, channel, arbitration_id, data) of a candump ``-l`` line (classic data frames)."""
    m = _CANDUMP_RE.match(line.strip())
    if m is None:
        raise LogFormatError(
            f"candump line {line.strip()!r} is not allowed: expected '(SEC.USEC) CHANNEL "
            "ID#HEXDATA' with 6 decimals, a 3- or 8-digit hex id and at most 8 data bytes"
        )
    sec, usec, channel, ident, hexdata = m.groups()
    if len(hexdata) % 2 or len(hexdata) > 2 * MAX_CAN_DLC:
        raise LogFormatError(
            f"candump payload {hexdata!r} is not allowed: an even number of hex digits, ≤ 16"
        )
    arbitration_id = int(ident, 16)
    if len(ident) == 3 and arbitration_id > MAX_STD_ID:
        raise LogFormatError(f"standard CAN id {ident} is not allowed: 000..7FF")
    if arbitration_id > MAX_EXT_ID:
        raise LogFormatError(f"extended CAN id {ident} is not allowed: ≤ 1FFFFFFF")
    return int(sec) * 1_000_000 + int(usec), channel, arbitration_id, bytes.fromhex(hexdata)
