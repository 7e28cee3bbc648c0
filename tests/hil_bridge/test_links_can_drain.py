"""EmulatedCanBus: drain(), reads at an instant already advanced to, FIFOs never read."""

from __future__ import annotations

import numpy as np

from hil_bridge.ports.can_emulated import CanNodeStats, EmulatedCanBus, EmulatedCanNode
from hil_bridge.scheduler import VirtualClock
from protocols.frames import CanFrame


def recv_all(node: EmulatedCanNode) -> list[CanFrame]:
    out = []
    while (f := node.recv()) is not None:
        out.append(f)
    return out


def _traffic(
    bus_reader: str, fifo: int, seed: int
) -> tuple[list[list[CanFrame]], dict[str, CanNodeStats]]:
    """Random bursts from two senders, read every few ms by ``bus_reader`` ('recv' or
    'drain'); the frames of each read and every node's counters at the end."""
    rng = np.random.default_rng(seed)
    clock = VirtualClock()
    bus = EmulatedCanBus(250_000, latency_us=30, clock=clock)
    a, b = bus.attach("a", tx_mailboxes=8), bus.attach("b", tx_mailboxes=8)
    rx = bus.attach("rx", rx_fifo_frames=fifo)
    bus.attach("mute", rx_fifo_frames=fifo)  # never read
    reads = []
    t = 0
    for _ in range(200):
        t += int(rng.integers(0, 3_000))
        clock.set(t)
        for node in (a, b):
            for _ in range(int(rng.integers(0, 4))):
                node.send(int(rng.integers(0, 0x800)), bytes(int(rng.integers(0, 9))))
        if rng.random() < 0.4:
            reads.append(rx.drain() if bus_reader == "drain" else recv_all(rx))
    return reads, bus.node_stats()


def test_drain_gives_what_recv_until_none_gives() -> None:
    for seed in range(5):
        for fifo in (2, 16):
            assert _traffic("drain", fifo, seed) == _traffic("recv", fifo, seed)


def test_a_node_that_never_reads_keeps_its_first_frames_and_counts_the_rest() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    tx = bus.attach("tx", tx_mailboxes=64)
    mute = bus.attach("mute", rx_fifo_frames=4)
    for k in range(20):
        clock.set(1_000 * k)
        tx.send(0x100 + k, bytes([k]))
    clock.set(100_000)
    st = mute.stats()
    assert (st.rx_frames, st.rx_overruns) == (4, 16)
    assert [f.data[0] for f in recv_all(mute)] == [0, 1, 2, 3]  # FIFO locked: newest lost


def test_frames_sent_after_a_read_at_the_same_instant_join_its_arbitration() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    a, b, rx = bus.attach("a"), bus.attach("b"), bus.attach("rx")
    clock.set(1_000)
    a.send(0x300, b"")
    assert rx.recv() is None  # the bus is advanced to 1000 µs here
    b.send(0x100, b"")  # queued at the same instant: arbitrates with 0x300
    clock.set(2_000)
    assert [f.arbitration_id for f in rx.drain()] == [0x100, 0x300]
