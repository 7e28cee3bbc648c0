"""Fault injection on EmulatedCanBus: drop, corrupt, delay, duplicate; seeded selection."""

from __future__ import annotations

import pytest

from hil_bridge.errors import LinkConfigError
from hil_bridge.ports.can_emulated import EmulatedCanBus, EmulatedCanNode
from hil_bridge.ports.can_faults import CanFault, FaultKind
from hil_bridge.scheduler import VirtualClock
from protocols.frames import CanFrame
from protocols.timing import can_frame_time_ns


def drain(node: EmulatedCanNode) -> list[CanFrame]:
    out = []
    while (f := node.recv()) is not None:
        out.append(f)
    return out


def setup(seed: int = 0) -> tuple[VirtualClock, EmulatedCanBus, EmulatedCanNode, EmulatedCanNode]:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock, seed=seed)
    return clock, bus, bus.attach("tx", tx_mailboxes=64), bus.attach("rx", rx_fifo_frames=256)


def test_drop_by_identifier_still_uses_the_bus() -> None:
    clock, bus, tx, rx = setup()
    handle = bus.inject(CanFault(FaultKind.DROP, arbitration_ids=frozenset({0x123})))
    for can_id in (0x100, 0x123, 0x200, 0x123):
        tx.send(can_id, b"\x01")
    clock.set(10_000)
    assert [f.arbitration_id for f in drain(rx)] == [0x100, 0x200]
    assert handle.applied == 2
    frames = bus.drain_frames()
    assert [(f.arbitration_id, f.faults) for f in frames] == [
        (0x100, ()),
        (0x123, ("drop",)),
        (0x123, ("drop",)),
        (0x200, ()),
    ]
    assert sum(bus.tick_bits().values()) == 4 * frames[0].bits


def test_corrupt_flips_the_chosen_byte() -> None:
    clock, bus, tx, rx = setup()
    bus.inject(CanFault(FaultKind.CORRUPT, byte_index=2, xor_mask=0x0F))
    tx.send(0x100, b"\x00\x11\x22\x33")
    tx.send(0x101, b"\x00")  # no byte 2: left alone
    clock.set(10_000)
    got = drain(rx)
    assert got[0].data == b"\x00\x11\x2d\x33"
    assert got[1].data == b"\x00"
    assert [f.faults for f in bus.drain_frames()] == [("corrupt",), ()]


def test_delay_postpones_and_can_reorder() -> None:
    clock, bus, tx, rx = setup()
    bus.inject(CanFault(FaultKind.DELAY, arbitration_ids=frozenset({0x100}), delay_us=2_000))
    tx.send(0x100, b"")
    tx.send(0x200, b"")
    clock.set(10_000)
    got = drain(rx)
    assert [f.arbitration_id for f in got] == [0x200, 0x100]
    end_first_ns = can_frame_time_ns(0, 1_000_000)
    assert got[1].timestamp_us == -(-(end_first_ns + 2_000_000) // 1000)


def test_duplicate_delivers_twice() -> None:
    clock, bus, tx, rx = setup()
    bus.inject(CanFault(FaultKind.DUPLICATE, max_count=1))
    tx.send(0x100, b"\x05")
    tx.send(0x101, b"\x06")
    clock.set(10_000)
    assert [(f.arbitration_id, f.data) for f in drain(rx)] == [
        (0x100, b"\x05"),
        (0x100, b"\x05"),
        (0x101, b"\x06"),
    ]
    assert rx.stats().rx_frames == 3


def test_time_window_sender_and_predicate() -> None:
    clock, bus, tx, rx = setup()
    other = bus.attach("other", tx_mailboxes=64)
    bus.inject(
        CanFault(
            FaultKind.DROP,
            start_us=1_000,
            end_us=3_000,
            senders=frozenset({"tx"}),
            predicate=lambda f: f.data[:1] == b"\x01",
        )
    )
    for t in (0, 1_500, 2_500, 3_500):
        clock.set(t)
        tx.send(0x100, b"\x01")
        tx.send(0x101, b"\x02")  # predicate false
        other.send(0x102, b"\x01")  # other sender
    clock.set(10_000)
    got = [(f.timestamp_us // 1_000, f.arbitration_id) for f in drain(rx)]
    dropped = {(1, 0x100), (2, 0x100)}
    assert not dropped & set(got)
    assert len(got) == 12 - 2


def _selection(seed: int) -> list[int]:
    clock, bus, tx, rx = setup(seed)
    bus.inject(CanFault(FaultKind.DROP, probability=0.5))
    for i in range(200):
        clock.set(i * 200)
        tx.send(0x100, bytes([i % 256]))
    clock.set(100_000)
    return [f.data[0] for f in drain(rx)]


def test_probabilistic_selection_is_seeded() -> None:
    a, b, c = _selection(1), _selection(1), _selection(2)
    assert a == b
    assert a != c
    assert 70 < len(a) < 130  # about half of 200 survive


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": FaultKind.DROP, "probability": 1.5}, "probability"),
        ({"kind": FaultKind.DELAY}, "delay_us"),
        ({"kind": FaultKind.CORRUPT, "byte_index": 8}, "byte_index"),
        ({"kind": FaultKind.CORRUPT, "xor_mask": 0}, "xor_mask"),
        ({"kind": "drop"}, "kind"),
        ({"kind": FaultKind.DROP, "start_us": 10, "end_us": 5}, "end_us"),
    ],
)
def test_bad_faults_are_refused(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(LinkConfigError, match=match):
        CanFault(**kwargs)  # type: ignore[arg-type]


def test_fault_changes_apply_from_now_on() -> None:
    clock, bus, tx, rx = setup()
    handle = bus.inject(CanFault(FaultKind.DROP))
    tx.send(0x100, b"")  # ends at 55 µs, while the fault is armed
    clock.set(1_000)
    handle.remove()  # nobody looked at the bus since t=0: the frame is still dropped
    tx.send(0x101, b"")
    clock.set(2_000)
    bus.inject(CanFault(FaultKind.DROP))  # 0x101 ended before this: delivered
    late = bus.attach("late")  # attached after both frames: sees neither
    assert [f.arbitration_id for f in drain(rx)] == [0x101]
    assert drain(late) == []
