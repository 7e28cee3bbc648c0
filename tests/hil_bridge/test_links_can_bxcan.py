"""The emulated node's receive path is an STM32F4 bxCAN: filter banks, two 3-frame FIFOs, the
interrupt into the software queue."""

from __future__ import annotations

import pytest

from hil_bridge.errors import LinkConfigError
from hil_bridge.ports.can_emulated import (
    BXCAN_FILTER_BANKS,
    CanFilter,
    EmulatedCanBus,
    filter_banks,
)
from hil_bridge.scheduler import VirtualClock
from protocols.can_codec import acceptance_filters, receiving_messages


def test_filter_banks_hold_four_exact_ids_or_two_masks() -> None:
    exact = [CanFilter(i) for i in range(9)]  # 3 banks in list mode
    masks = [CanFilter(0x100 * i, 0x700) for i in range(3)]  # 2 banks in mask mode
    assert filter_banks(exact) == 3 and filter_banks(masks) == 2
    assert filter_banks([*exact, *masks]) == 5
    assert filter_banks([CanFilter(1, fifo=0), CanFilter(2, fifo=1)]) == 2  # a bank, a FIFO
    stm32 = [CanFilter(i, m) for i, m in acceptance_filters(receiving_messages("STM32"))]
    assert filter_banks(stm32) == 2


def test_more_filters_than_banks_are_refused() -> None:
    bus = EmulatedCanBus(clock=VirtualClock())
    node = bus.attach("n")
    node.set_filters([(i, 0x7FF) for i in range(4 * BXCAN_FILTER_BANKS)])  # just fits
    with pytest.raises(LinkConfigError, match="filter banks"):
        node.set_filters([(i, 0x7FF) for i in range(4 * BXCAN_FILTER_BANKS + 1)])
    with pytest.raises(LinkConfigError, match="CAN filter id"):
        node.set_filters([(0x800, 0x7FF)])


def test_a_filtered_node_costs_nothing_at_any_rate() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    rx = bus.attach("stm32", rx_fifo_frames=16)
    rx.set_filters(acceptance_filters(["IMU_YAW"]))
    bus.add_traffic("flood", 0x7FF, 8, 135)  # back to back: the bus full
    tx = bus.attach("imu")
    for k in range(50):
        clock.set(k * 20_000)
        tx.send(0x110, bytes(6))
        clock.set(k * 20_000 + 1_000)
        assert [f.arbitration_id for f in rx.drain()] in ([0x110], [])
    st = rx.stats()
    assert st.rx_overruns == 0 and st.hw_overruns == 0 and st.rx_filtered > 5_000


def test_the_queue_overflows_when_the_filter_passes_too_much() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    rx = bus.attach("rx", rx_fifo_frames=16)
    rx.set_filters([(0x7FF, 0x7FF)])
    bus.add_traffic("flood", 0x7FF, 8, 1_000)  # 20 frames a tick, read once a tick
    clock.set(20_000)
    assert len(rx.drain()) == 16 and rx.stats().rx_overruns == 4


def test_the_hardware_fifo_overruns_when_the_interrupt_is_held_off() -> None:
    # with the interrupt 1 ms late, frames 135 µs apart pile up in the 3-frame FIFO
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    rx = bus.attach("rx", rx_fifo_frames=64, isr_latency_us=1_000)
    tx = bus.attach("tx", tx_mailboxes=16)
    for _ in range(10):
        tx.send(0x100, bytes(8))
    clock.set(5_000)
    got = rx.drain()
    st = rx.stats()
    assert st.hw_overruns > 0 and len(got) + st.hw_overruns == 10
    # at the emulated 2 µs nothing is lost
    fast = bus.attach("fast", rx_fifo_frames=64)
    for _ in range(10):
        tx.send(0x100, bytes(8))
    clock.set(10_000)
    assert len(fast.drain()) == 10 and fast.stats().hw_overruns == 0


def test_two_fifos_fill_independently() -> None:
    clock = VirtualClock()
    bus = EmulatedCanBus(clock=clock)
    rx = bus.attach("rx", rx_fifo_frames=64, isr_latency_us=10_000)
    rx.set_filters([CanFilter(0x100, fifo=0), CanFilter(0x200, fifo=1)])
    tx = bus.attach("tx", tx_mailboxes=16)
    for _ in range(3):
        tx.send(0x100, bytes(8))
        tx.send(0x200, bytes(8))
    clock.set(30_000)
    assert len(rx.drain()) == 6 and rx.stats().hw_overruns == 0  # three in each
