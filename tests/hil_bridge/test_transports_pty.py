"""PtySerialPair and PySerialPort: raw mode, 64 KiB transfers, drops, peer close, loop://."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from firmware_py.stm32.hal import SerialPort
from hil_bridge.errors import LinkConfigError, PeerClosedError
from hil_bridge.ports.pty import PtySerialPair
from hil_bridge.ports.serial_device import PySerialPort

ALL_BYTES = bytes(range(256))

REPO_ROOT = Path(__file__).resolve().parents[2]  # children import the packages from here


def read_exactly(port: SerialPort, n: int, timeout_s: float = 5.0) -> bytes:
    out = bytearray()
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        chunk = port.read(n - len(out))
        if chunk:
            out += chunk
        else:
            time.sleep(0.0005)
    return bytes(out)


def test_all_byte_values_pass_unchanged_both_ways() -> None:
    with PtySerialPair() as pair:
        assert pair.slave is not None
        data = ALL_BYTES * 4  # CR, LF, XON/XOFF, ^D, DEL … all raw
        assert pair.master.write(data) == len(data)
        assert read_exactly(pair.slave, len(data)) == data
        assert pair.slave.write(data) == len(data)
        assert read_exactly(pair.master, len(data)) == data
        time.sleep(0.02)
        assert pair.master.read() == b""  # no echo
        assert pair.slave.read() == b""


@pytest.mark.parametrize("direction", ["master_to_slave", "slave_to_master"])
def test_64_kib_transfer_with_a_reader_thread(direction: str) -> None:
    data = np.random.default_rng(5).integers(0, 256, 64 * 1024, dtype=np.uint8).tobytes()
    with PtySerialPair() as pair:
        assert pair.slave is not None
        src, dst = (
            (pair.master, pair.slave)
            if direction == "master_to_slave"
            else (pair.slave, pair.master)
        )
        got: list[bytes] = []
        reader = threading.Thread(target=lambda: got.append(read_exactly(dst, len(data), 10.0)))
        reader.start()
        for i in range(0, len(data), 4096):
            src.write_all(data[i : i + 4096], timeout_s=5.0)
        reader.join(timeout=15.0)
        assert got and got[0] == data


def test_write_without_reader_drops_and_counts() -> None:
    with PtySerialPair() as pair:
        assert pair.slave is not None
        data = bytes(i % 251 for i in range(64 * 1024))
        accepted = pair.master.write(data)
        assert 1_000 < accepted < len(data)  # the pty buffer, some KB
        assert pair.master.bytes_dropped == len(data) - accepted
        assert read_exactly(pair.slave, accepted) == data[:accepted]


def test_peer_close_is_reported() -> None:
    pair = PtySerialPair()
    assert pair.slave is not None
    pair.slave.write(b"last words")
    time.sleep(0.02)
    pair.slave.close()
    with pytest.raises(PeerClosedError):
        for _ in range(5):
            pair.master.read()
    pair.close()


CHILD = """
import sys, time
from hil_bridge.ports import open_serial
port = open_serial("pty", path=sys.argv[1])
print("open", flush=True)
buf = b""
deadline = time.monotonic() + 10
while len(buf) < 256 and time.monotonic() < deadline:
    buf += port.read()
    time.sleep(0.001)
port.write_all(bytes(reversed(buf)))
time.sleep(0.2)
"""


def test_cross_process_through_the_slave_path() -> None:
    with PtySerialPair(open_slave=False) as pair:
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, pair.slave_path],
            stdout=subprocess.PIPE,
            text=True,
            cwd=REPO_ROOT,
        )
        try:
            assert child.stdout is not None
            assert child.stdout.readline().strip() == "open"  # open before we write
            pair.release_slave_hold()
            pair.master.write_all(ALL_BYTES)
            assert read_exactly(pair.master, 256) == bytes(reversed(ALL_BYTES))
        finally:
            child.wait(timeout=10)
        assert child.returncode == 0
        with pytest.raises(PeerClosedError):
            pair.master.read()


def test_pyserial_loop_url_is_non_blocking() -> None:
    port = PySerialPort("loop://", write_timeout_s=None)
    try:
        assert port.read() == b""
        assert port.write(ALL_BYTES) == 256
        assert port.read(100) == ALL_BYTES[:100]
        assert port.read() == ALL_BYTES[100:]
        big = bytes(5_000)
        assert port.write(big) == 4_096  # loop:// holds 4096 bytes: the rest is dropped
        assert port.bytes_dropped == 5_000 - 4_096
    finally:
        port.close()


def test_zero_write_timeout_is_refused() -> None:
    with pytest.raises(LinkConfigError, match="write_timeout_s"):
        PySerialPort("loop://", write_timeout_s=0)
