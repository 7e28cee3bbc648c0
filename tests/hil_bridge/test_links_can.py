"""EmulatedCanBus: arbitration, frame timing, load, FIFOs, mailboxes, filters, sources."""

from __future__ import annotations

import pytest

from hil_bridge.errors import FrameError, LinkConfigError
from hil_bridge.ports.can_emulated import CanFilter, EmulatedCanBus, EmulatedCanNode
from hil_bridge.scheduler import VirtualClock
from protocols.frames import CanFrame
from protocols.timing import can_budget_bits, can_frame_bits, can_frame_time_ns


def _ceil_us(t_ns: int) -> int:
    return -(-t_ns // 1000)


def drain(node: EmulatedCanNode) -> list[CanFrame]:
    out = []
    while (f := node.recv()) is not None:
        out.append(f)
    return out


def test_arbitration_lowest_id_first_among_pending() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    a, b, c = (bus.attach(n) for n in "abc")
    rx = bus.attach("rx", rx_fifo_frames=16)
    assert a.send(0x300, b"\x03")
    assert b.send(0x100, b"\x01")
    assert c.send(0x200, b"\x02")
    assert a.send(0x050, b"\x00")
    clock.set(10_000)
    assert [f.arbitration_id for f in drain(rx)] == [0x050, 0x100, 0x200, 0x300]


def test_frame_pending_behind_a_busy_bus_arbitrates_at_idle() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    a, b, c, rx = (bus.attach(n) for n in ("a", "b", "c", "rx"))
    a.send(0x400, bytes(8))  # alone at t=0: starts at once
    clock.set(10)
    b.send(0x300, b"")
    c.send(0x100, b"")
    clock.set(5_000)
    assert [f.arbitration_id for f in drain(rx)] == [0x400, 0x100, 0x300]


def test_frames_queued_at_the_idle_instant_join_arbitration() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    a, b, c, rx = (bus.attach(n) for n in ("a", "b", "c", "rx"))
    a.send(0x300, b"")  # 0 bytes at 1 Mbit/s: 55 bits → 55 µs
    clock.set(10)
    a.send(0x250, b"")  # pending since 10 µs
    t_idle_us = can_frame_time_ns(0, 1_000_000) // 1000
    assert t_idle_us == 55
    clock.set(t_idle_us)
    b.send(0x200, b"")
    c.send(0x100, b"")  # queued exactly when the bus goes idle: its SOF coincides
    clock.set(5_000)
    assert [f.arbitration_id for f in drain(rx)] == [0x300, 0x100, 0x200, 0x250]


@pytest.mark.parametrize("bitrate", [1_000_000, 500_000, 125_000])
@pytest.mark.parametrize("latency_us", [0, 40])
def test_frame_times_match_the_timing_model(bitrate: int, latency_us: int) -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(bitrate, latency_us=latency_us, clock=clock)
    nodes = [bus.attach(f"n{dlc}", tx_mailboxes=1) for dlc in range(9)]
    rx = bus.attach("rx", rx_fifo_frames=16)
    for dlc, node in enumerate(nodes):
        node.send(0x100 + dlc, bytes(range(dlc)))
    clock.set(100_000)
    frames = bus.drain_frames()
    received = drain(rx)
    t = 0
    for dlc, (bf, rf) in enumerate(zip(frames, received, strict=True)):
        assert bf.arbitration_id == rf.arbitration_id == 0x100 + dlc
        assert bf.start_ns == t
        assert bf.end_ns - bf.start_ns == can_frame_time_ns(dlc, bitrate)
        assert bf.bits == can_frame_bits(dlc)
        assert rf.timestamp_us == _ceil_us(bf.end_ns + latency_us * 1000)
        assert rf.data == bytes(range(dlc))
        t = bf.end_ns


def test_bus_load_per_tick() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(125_000, clock=clock)
    assert bus.budget_bits == can_budget_bits(125_000) == 2_500
    tx = bus.attach("tx", tx_mailboxes=64)
    bus.attach("rx", rx_fifo_frames=64)
    for i in range(20):
        tx.send(0x10 + i, bytes(8))
    clock.set(60_000)
    # 8-byte frame: 135 bits = 1080 µs at 125 kbit/s; frames start at k·1080 µs.
    per_tick: dict[int, int] = {}
    for k in range(20):
        tick = k * 1080 // 20_000
        per_tick[tick] = per_tick.get(tick, 0) + 135
    assert bus.tick_bits() == per_tick == {0: 19 * 135, 1: 135}
    assert bus.tick_load() == {0: 19 * 135 / 2_500, 1: 135 / 2_500}
    assert bus.utilization() == pytest.approx(20 * 1080 / 60_000)


def test_rx_fifo_overflow_is_counted() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    tx = bus.attach("tx", tx_mailboxes=8)
    rx = bus.attach("rx", rx_fifo_frames=3)
    for i in range(5):
        tx.send(0x100 + i, bytes([i]))
    clock.set(5_000)
    got = drain(rx)
    assert [f.arbitration_id for f in got] == [0x100, 0x101, 0x102]  # newest lost (locked)
    st = rx.stats()
    assert (st.rx_frames, st.rx_overruns) == (3, 2)
    tx.send(0x200, b"")
    clock.set(6_000)
    assert [f.arbitration_id for f in drain(rx)] == [0x200]


def test_tx_mailbox_full_returns_false_until_a_frame_is_sent() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    tx = bus.attach("tx")  # 3 mailboxes, as bxCAN
    bus.attach("rx")
    assert [tx.send(0x100 + i, bytes(8)) for i in range(4)] == [True, True, True, False]
    assert tx.stats().tx_full == 1
    end_first_us = _ceil_us(can_frame_time_ns(8, 1_000_000))
    clock.set(end_first_us - 1)
    assert not tx.send(0x7FF, b"")
    clock.set(end_first_us)
    assert tx.send(0x7FF, b"")
    clock.set(10_000)
    st = tx.stats()
    assert (st.tx_frames, st.tx_full) == (4, 2)


def test_filters_and_no_self_reception() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    tx = bus.attach("tx", tx_mailboxes=8)
    only_1xx = bus.attach("f", filters=[CanFilter(0x100, 0x700)])
    pairs = bus.attach("p", filters=[(0x205, 0x7FF), (0x300, 0x7F0)])
    for can_id in (0x100, 0x1FF, 0x205, 0x30A, 0x400):
        tx.send(can_id, b"")
    clock.set(5_000)
    assert [f.arbitration_id for f in drain(only_1xx)] == [0x100, 0x1FF]
    assert [f.arbitration_id for f in drain(pairs)] == [0x205, 0x30A]
    assert only_1xx.stats().rx_filtered == 3
    assert drain(tx) == []


def test_ideal_bus_delivers_at_send_time() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(125_000, ideal=True, latency_us=500, clock=clock)
    tx = bus.attach("tx", tx_mailboxes=1)
    rx = bus.attach("rx", rx_fifo_frames=64)
    clock.set(777)
    assert all(tx.send(0x100, bytes(8)) for _ in range(30))  # mailboxes never fill
    got = drain(rx)
    assert len(got) == 30
    assert all(f.timestamp_us == 777 for f in got)
    assert bus.tick_bits() == {0: 30 * 135}


def test_periodic_traffic_source() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    rx = bus.attach("rx", rx_fifo_frames=64)
    src = bus.add_traffic("noise", 0x7F0, 8, 1_000, phase_us=250, payload=b"ABCDEFGH")
    clock.set(10_000)
    got = drain(rx)
    assert len(got) == 10  # emitted at 250, 1250, …, 9250 µs
    assert [f.timestamp_us for f in got] == [
        _ceil_us(250_000 + k * 1_000_000 + can_frame_time_ns(8, 1_000_000)) for k in range(10)
    ]
    assert got[0].data == b"ABCDEFGH"
    assert src.emitted == 10 and src.node.stats().tx_frames == 10


def test_source_overloads_a_slow_bus() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(125_000, clock=clock)
    rx = bus.attach("rx", rx_fifo_frames=1_000)
    fw = bus.attach("fw")
    src = bus.add_traffic("flood", 0x010, 8, 500)  # wants 2 frames/ms, bus carries 0.93
    clock.set(5_000)
    assert fw.send(0x300, b"\x01")  # low priority: starved while the flood is pending
    clock.set(100_000)
    assert src.node.stats().tx_full > 0
    assert all(load == pytest.approx(1.0, abs=0.06) for load in bus.tick_load().values())
    ids = [f.arbitration_id for f in drain(rx)]
    assert 0x300 not in ids
    assert bus.pending_frames() >= 1


def test_node_and_frame_validation() -> None:
    bus = EmulatedCanBus(clock=VirtualClock())
    node = bus.attach("n")
    with pytest.raises(FrameError, match=r"0\.\.0x7FF"):
        node.send(0x800, b"")
    with pytest.raises(FrameError, match=r"0\.\.8"):
        node.send(0x100, bytes(9))
    with pytest.raises(LinkConfigError, match="already attached"):
        bus.attach("n")
    with pytest.raises(LinkConfigError, match="rx_fifo_frames"):
        bus.attach("m", rx_fifo_frames=0)
    with pytest.raises(LinkConfigError, match="filter"):
        bus.attach("k", filters=["0x100"])  # type: ignore[list-item]
    with pytest.raises(LinkConfigError, match="bitrate"):
        EmulatedCanBus(0, clock=VirtualClock())
    with pytest.raises(FrameError, match="payload"):
        bus.add_traffic("t", 0x100, 2, 1000, payload=b"\x00")
