"""The UART meter of the real-time mode against the emulated line of the lockstep run."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.stm32.hal import SerialPort
from hil_bridge.errors import LinkConfigError
from hil_bridge.ports.metered_serial import MeteredSerial, UartMeterParams, UartMeterState, charge
from hil_bridge.ports.serial_device import PySerialPort
from hil_bridge.ports.uart_emulated import EmulatedUartLink
from hil_bridge.scheduler import VirtualClock

writes = st.lists(
    st.tuples(st.integers(0, 30_000), st.integers(0, 700)),  # (gap µs, bytes)
    min_size=1,
    max_size=40,
)


@settings(max_examples=150, deadline=None)
@given(writes, st.sampled_from([9600, 57600, 115200, 921600]), st.integers(16, 2048))
def test_meter_charges_ticks_and_drops_exactly_as_the_emulated_link(
    seq: list[tuple[int, int]], baud: int, tx_buffer: int
) -> None:
    clock = VirtualClock()
    link = EmulatedUartLink(baud, tx_buffer_bytes=tx_buffer, clock=clock)
    params = UartMeterParams(baud, tx_buffer)
    state = UartMeterState()
    ticks: dict[int, int] = {}
    dropped = 0
    t = 0
    for gap, n in seq:
        t += gap
        clock.set(t)
        accepted = link.send(bytes(n))
        state, c = charge(params, state, t * 1000, n)
        assert c.accepted == accepted
        assert c.accepted + c.dropped == n
        dropped += c.dropped
        for k, b in c.starts:
            ticks[k] = ticks.get(k, 0) + b
    assert dict(sorted(ticks.items())) == link.tick_bytes()
    assert dropped == link.stats().bytes_dropped


def test_budget_at_115200_and_a_full_tick() -> None:
    p = UartMeterParams(115_200)
    assert p.budget_bytes == 230
    state, c = charge(p, UartMeterState(), 0, 300)
    assert c.accepted == 300
    # 20 ms / 86.806 µs: byte 230 still starts in tick 0, byte 231 in tick 1
    assert c.starts == ((0, 231), (1, 69))
    assert state.free_ns == 300 * p.byte_ns


def test_transmit_buffer_full_drops_the_tail() -> None:
    p = UartMeterParams(115_200, tx_buffer_bytes=100)
    state, c1 = charge(p, UartMeterState(), 0, 80)
    state, c2 = charge(p, state, 0, 80)  # 80 still unsent: 20 fit
    assert (c1.accepted, c2.accepted, c2.dropped) == (80, 20, 60)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [({"baud": 0}, "baud"), ({"baud": 9600, "tx_buffer_bytes": 0}, "tx_buffer_bytes")],
)
def test_meter_params_refuse_bad_values(kwargs: dict[str, int], word: str) -> None:
    with pytest.raises(LinkConfigError, match=word):
        UartMeterParams(**kwargs)


def test_negative_write_is_refused() -> None:
    with pytest.raises(LinkConfigError, match="n_bytes"):
        charge(UartMeterParams(9600), UartMeterState(), 0, -1)


class _Sink(SerialPort):
    def __init__(self, room: int) -> None:
        self.room = room
        self.got = b""

    def write(self, data: bytes) -> int:
        n = min(len(data), self.room)
        self.room -= n
        self.got += data[:n]
        return n

    def read(self, max_bytes: int = 4096) -> bytes:
        return b""


def test_metered_serial_counts_per_tick_over_budget_and_both_kinds_of_drop() -> None:
    clock = VirtualClock()
    sink = _Sink(room=500)
    port = MeteredSerial(sink, clock, UartMeterParams(115_200, tx_buffer_bytes=1024))
    assert port.write(b"\x01" * 240) == 240
    assert port.over_budget_ticks() == [0]  # 231 starts in tick 0 > 230
    clock.set(100_000)  # line idle again
    assert port.write(b"\x02" * 400) == 260  # the OS took 260 of the 400 the meter accepted
    assert port.os_dropped == 140
    assert port.bytes_dropped == 0
    assert port.bytes_written == 500
    assert port.tick_bytes[5] == 231
    clock.set(100_001)
    port.write(b"\x03" * 2000)  # past the modelled 1024 B buffer
    assert port.bytes_dropped > 0


def test_metered_serial_over_a_pyserial_loop_url_round_trips() -> None:
    clock = VirtualClock()
    # pyserial's loop:// refuses a write longer than write_timeout at its baud rate
    loop = PySerialPort("loop://", baudrate=4_000_000)
    try:
        port = MeteredSerial(loop, clock, UartMeterParams(115_200))
        payload = bytes(range(256)) * 2
        assert port.write(payload) == len(payload)
        got = b""
        for _ in range(50):
            got += port.read()
            if len(got) == len(payload):
                break
        assert got == payload
        assert sum(port.tick_bytes.values()) == len(payload)
    finally:
        loop.close()
