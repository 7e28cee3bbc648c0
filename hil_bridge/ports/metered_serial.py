"""The UART meter: charges a pty's bytes against the line's baud rate, in real time.

A pty moves megabytes per second whatever the baud rate, so the line is modelled in
software (:func:`charge`, a pure step function, and :class:`MeteredSerial`, the serial
HAL around it): each write is serialized after the previous one at ``bits_per_byte /
baud`` per byte, a transmit buffer of ``tx_buffer_bytes`` holds what is not serialized yet
(the rest is dropped and counted, as the MCU's DMA ring would), and the bytes whose
serialization *starts* in each 20 ms window are counted against ``baud / 10 · 0.02 s`` --
the same arithmetic as the emulated link of the lockstep run
(:class:`~hil_bridge.ports.uart_emulated.EmulatedUartLink`). The bytes themselves cross
the pty at once. Times are integer ns inside the meter, µs at the clock.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.hal import Clock, SerialPort
from hil_bridge.errors import LinkConfigError
from protocols.timing import UART_8N1_BITS_PER_BYTE, uart_budget_bytes, uart_byte_time_ns

__all__ = ["MeteredSerial", "UartCharge", "UartMeterParams", "UartMeterState", "charge"]


@dataclass(frozen=True, slots=True)
class UartMeterParams:
    """The line a pty stands for."""

    baud: int  # [bit/s]
    tx_buffer_bytes: int = 1024  # [B] transmit buffer of the sender
    bits_per_byte: int = UART_8N1_BITS_PER_BYTE  # 8N1: start + 8 data + stop
    tick_us: int = CONTROL_PERIOD_US  # [µs] window the budget is counted in

    def __post_init__(self) -> None:
        if self.baud <= 0:
            raise LinkConfigError(f"baud = {self.baud} is not allowed: > 0")
        if self.tx_buffer_bytes < 1:
            raise LinkConfigError(f"tx_buffer_bytes = {self.tx_buffer_bytes} is not allowed: ≥ 1")
        if self.tick_us <= 0:
            raise LinkConfigError(f"tick_us = {self.tick_us} is not allowed: > 0")

    @property
    def byte_ns(self) -> int:
        """Time on the line of one character [ns]."""
        return uart_byte_time_ns(self.baud, self.bits_per_byte)

    @property
    def budget_bytes(self) -> int:
        """Characters one tick carries: baud / bits_per_byte · tick [B]."""
        return uart_budget_bytes(self.baud, self.bits_per_byte, self.tick_us)


@dataclass(frozen=True, slots=True)
class UartMeterState:
    """The modelled line."""

    free_ns: int = 0  # [ns] end of the serialization of the last accepted byte


@dataclass(frozen=True, slots=True)
class UartCharge:
    """What one write cost."""

    accepted: int  # [B] fitted the transmit buffer
    dropped: int  # [B] did not fit
    starts: tuple[tuple[int, int], ...]  # (tick, bytes whose serialization starts in it)


def charge(
    params: UartMeterParams, state: UartMeterState, t_ns: int, n_bytes: int
) -> tuple[UartMeterState, UartCharge]:
    """Charge a write of ``n_bytes`` at ``t_ns`` to the modelled line.

    A byte occupies the transmit buffer from its write until its serialization ends, as
    in the emulated link: the buffer holds ⌈(free − t) / byte_time⌉ bytes at ``t``.
    """
    if n_bytes < 0:
        raise LinkConfigError(f"n_bytes = {n_bytes} is not allowed: ≥ 0")
    b = params.byte_ns
    pending = -(-(state.free_ns - t_ns) // b) if state.free_ns > t_ns else 0
    accepted = max(0, min(n_bytes, params.tx_buffer_bytes - pending))
    if accepted == 0:
        return state, UartCharge(0, n_bytes, ())
    start = max(t_ns, state.free_ns)
    tick_ns = params.tick_us * 1000
    starts: list[tuple[int, int]] = []
    first, last = start // tick_ns, (start + (accepted - 1) * b) // tick_ns
    for j in range(first, last + 1):
        # byte i starts at start + i·b; those in [j·T, (j+1)·T)
        lo = max(0, -(-(j * tick_ns - start) // b))
        hi = min(accepted, -(-((j + 1) * tick_ns - start) // b))
        if hi > lo:
            starts.append((j, hi - lo))
    return UartMeterState(start + accepted * b), UartCharge(
        accepted, n_bytes - accepted, tuple(starts)
    )


class MeteredSerial(SerialPort):
    """A serial port whose writes are charged to a modelled line (see :func:`charge`).

    Bytes beyond the modelled transmit buffer are dropped and counted in
    ``bytes_dropped``; bytes the OS refused (a full pty) in ``os_dropped``. ``tick_bytes``
    maps each tick to the bytes whose serialization started in it.
    """

    def __init__(self, inner: SerialPort, clock: Clock, params: UartMeterParams) -> None:
        self.inner = inner
        self.clock = clock
        self.params = params
        self.state = UartMeterState()
        self.tick_bytes: dict[int, int] = {}
        self.bytes_written = 0  # [B] handed to the OS
        self.bytes_dropped = 0  # [B] did not fit the modelled transmit buffer
        self.os_dropped = 0  # [B] the OS buffer refused

    def write(self, data: bytes) -> int:
        """Charge, then write what the modelled buffer accepted; return that count."""
        data = bytes(data)
        if not data:
            return 0
        self.state, c = charge(self.params, self.state, self.clock.micros() * 1000, len(data))
        self.bytes_dropped += c.dropped
        for tick, n in c.starts:
            self.tick_bytes[tick] = self.tick_bytes.get(tick, 0) + n
        if c.accepted == 0:
            return 0
        n_os = self.inner.write(data[: c.accepted])
        self.bytes_written += n_os
        self.os_dropped += c.accepted - n_os
        return n_os

    def read(self, max_bytes: int = 4096) -> bytes:
        """Read through (received bytes are not charged: the sender pays)."""
        return self.inner.read(max_bytes)

    def over_budget_ticks(self) -> list[int]:
        """Ticks whose serialization starts exceed the per-tick budget."""
        budget = self.params.budget_bytes
        return sorted(k for k, n in self.tick_bytes.items() if n > budget)
