"""SocketcandHub with python-can's stock socketcand client, in-process and cross-process."""

from __future__ import annotations

import itertools
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from hil_bridge.errors import FrameError, LinkError
from hil_bridge.ports import open_can
from hil_bridge.ports.python_can import PythonCanPort
from hil_bridge.ports.socketcand_hub import SocketcandHub
from protocols.frames import CanFrame
from protocols.timing import can_frame_bits, can_frame_time_ns

REPO_ROOT = Path(__file__).resolve().parents[2]  # children import the packages from here


@pytest.fixture
def hub() -> Iterator[SocketcandHub]:
    with SocketcandHub(raw_grace_s=0.02) as h:
        yield h


def wait_raw(hub: SocketcandHub, n: int, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while hub.raw_clients() < n:
        assert time.monotonic() < deadline, "clients did not reach raw mode"
        time.sleep(0.002)
    time.sleep(0.05)  # past the hub's handshake grace period


def recv_n(port: PythonCanPort, n: int, timeout_s: float = 5.0) -> list[CanFrame]:
    out: list[CanFrame] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        f = port.recv()
        if f is None:
            time.sleep(0.0005)
        else:
            out.append(f)
    return out


def test_two_python_can_clients_exchange_frames(hub: SocketcandHub) -> None:
    a = can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="can0")
    b = can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="can0")
    try:
        wait_raw(hub, 2)
        a.send(can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False))
        a.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))
        b.send(can.Message(arbitration_id=0x042, data=bytes(range(8)), is_extended_id=False))
        got_b = [b.recv(timeout=2.0), b.recv(timeout=2.0)]
        got_a = a.recv(timeout=2.0)
        assert b.recv(timeout=0.05) is None  # a sender does not get its own frames
    finally:
        a.shutdown()
        b.shutdown()
    assert [(m.arbitration_id, bytes(m.data)) for m in got_b if m] == [
        (0x123, b"\x01\x02\x03"),
        (0x7FF, b""),
    ]
    assert got_a is not None and (got_a.arbitration_id, bytes(got_a.data)) == (
        0x042,
        bytes(range(8)),
    )
    st = hub.stats()
    assert (st.frames, st.payload_bytes, st.bad_commands) == (3, 11, 0)
    assert st.bits == can_frame_bits(3) + can_frame_bits(0) + can_frame_bits(8)
    log = hub.drain_log()
    assert sorted(f.arbitration_id for f in log) == [0x042, 0x123, 0x7FF]
    assert all(f.receivers == 1 for f in log)
    assert hub.drain_log() == []


def test_python_can_port_round_trip_and_skips(hub: SocketcandHub) -> None:
    a = open_can("socketcand", port=hub.port)
    b = open_can("socketcand", port=hub.port)
    raw = can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="can0")
    assert isinstance(a, PythonCanPort) and isinstance(b, PythonCanPort)
    try:
        wait_raw(hub, 3)
        raw.send(can.Message(arbitration_id=0x1ABCDE, data=b"\x09", is_extended_id=True))
        deadline = time.monotonic() + 5.0
        while b.rx_skipped == 0:  # not a classic 2.0A frame: skipped, never returned
            assert b.recv() is None
            assert time.monotonic() < deadline, "extended frame never arrived"
            time.sleep(0.001)
        for i in range(50):
            assert a.send(0x200, bytes([i]))  # one identifier: order must be kept
        frames = recv_n(b, 50)
        assert [f.data[0] for f in frames] == list(range(50))
        assert a.tx_frames == 50 and b.rx_frames == 50
        assert b.rx_skipped == 1
        assert all(f.timestamp_us >= 0 for f in frames)
        assert frames == sorted(frames, key=lambda f: f.timestamp_us)
        with pytest.raises(FrameError):
            a.send(0x800, b"")
    finally:
        a.close()
        b.close()
        raw.shutdown()


def test_hub_orders_a_batch_by_identifier(hub: SocketcandHub) -> None:
    rx = open_can("socketcand", port=hub.port)
    assert isinstance(rx, PythonCanPort)
    with socket.create_connection((hub.host, hub.port)) as s:
        assert s.recv(64) == b"< hi >"
        s.sendall(b"< open can0 >")
        assert s.recv(64) == b"< ok >"
        s.sendall(b"< rawmode >")
        assert s.recv(64) == b"< ok >"
        wait_raw(hub, 2)
        s.sendall(b"< send 300 1 3 >< send 100 1 1 >< send 200 1 2 >< bogus >")
        frames = recv_n(rx, 3)
    rx.close()
    assert [f.arbitration_id for f in frames] == [0x100, 0x200, 0x300]
    assert hub.stats().bad_commands == 1


def test_paced_hub_charges_frame_time() -> None:
    bitrate = 125_000
    with SocketcandHub(bitrate=bitrate, raw_grace_s=0.0) as hub:
        tx = open_can("socketcand", port=hub.port)
        rx = open_can("socketcand", port=hub.port)
        assert isinstance(rx, PythonCanPort)
        wait_raw(hub, 2)
        for i in range(20):
            tx.send(0x100, bytes([i] * 8))
        frames = recv_n(rx, 20)
        tx.close()  # type: ignore[attr-defined]
        rx.close()
    assert len(frames) == 20
    frame_us = can_frame_time_ns(8, bitrate) / 1000  # 1080 µs
    gaps = [b.timestamp_us - a.timestamp_us for a, b in itertools.pairwise(frames)]
    assert min(gaps) >= frame_us - 1  # stamped at end of frame; frames never overlap
    assert frames[-1].timestamp_us - frames[0].timestamp_us >= 19 * frame_us - 1


def test_unknown_channel_is_refused(hub: SocketcandHub) -> None:
    with pytest.raises(LinkError, match="can7"):
        open_can("socketcand", port=hub.port, channel="can7")


CHILD = """
import sys, time
from hil_bridge.ports import open_can
port = open_can("socketcand", port=int(sys.argv[1]))
print("ready", flush=True)
got = []
deadline = time.monotonic() + 10
while len(got) < 5 and time.monotonic() < deadline:
    f = port.recv()
    if f is None:
        time.sleep(0.001)
    else:
        got.append(f)
for f in got:  # echo each frame back with id + 1 and the payload reversed
    port.send(f.arbitration_id + 1, bytes(reversed(f.data)))
print(len(got), flush=True)
time.sleep(0.3)
port.close()
"""


def test_round_trip_across_a_subprocess(hub: SocketcandHub) -> None:
    port = open_can("socketcand", port=hub.port)
    assert isinstance(port, PythonCanPort)
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(hub.port)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        wait_raw(hub, 2)
        for i in range(5):
            port.send(0x300 + 2 * i, bytes([i, i + 1, i + 2]))
        echoes = recv_n(port, 5, timeout_s=10.0)
        assert child.stdout.readline().strip() == "5"
    finally:
        child.wait(timeout=10)
        port.close()
    assert child.returncode == 0
    assert [(f.arbitration_id, f.data) for f in echoes] == [
        (0x301 + 2 * i, bytes([i + 2, i + 1, i])) for i in range(5)
    ]
