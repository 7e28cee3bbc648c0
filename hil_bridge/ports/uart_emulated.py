"""Emulated UART in virtual time: one direction, and a full-duplex pair.

Every link reads the time from a shared :class:`~firmware_py.stm32.hal.Clock` (the
scheduler's :class:`~hil_bridge.scheduler.VirtualClock`) and evaluates itself lazily: a
write at time t is placed on the wire at once, a read at time t returns exactly what has
arrived by t. Nothing here reads the wall clock or starts a thread, and the only
randomness (the jitter) comes from seeded ``numpy.random.Generator`` objects, so a run
repeats bit for bit.

Timing (protocols.timing): one character takes ``uart_byte_time_ns(baud, bits)`` ns
(86,806 ns at 115200 8N1), characters are sent back to back, and byte i of a burst
becomes readable at ``end of its serialization + latency + jitter``. Times are kept in
ns internally; the clock and the HAL speak µs.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from firmware_py.stm32.hal import Clock, SerialPort
from hil_bridge.errors import FrameError, LinkConfigError, LinkError
from hil_bridge.ports._common import DEFAULT_UART_TX_BUFFER, NS_PER_US, ceil_div, int_param
from protocols.timing import (
    TICK_US,
    UART_8N1_BITS_PER_BYTE,
    uart_budget_bytes,
    uart_byte_time_ns,
)

__all__ = [
    "DEFAULT_UART_TX_BUFFER",
    "EmulatedUartLink",
    "Seed",
    "UartChunk",
    "UartEndpoint",
    "UartPair",
    "UartRxEnd",
    "UartStats",
    "UartTxEnd",
]

Seed = int | np.random.SeedSequence


@dataclass(frozen=True, slots=True)
class UartChunk:
    """One ``write()`` on a UART direction, as the recorder stores it."""

    t_us: int  # [µs] time of the write
    data: bytes  # bytes accepted into the transmit buffer
    dropped: int  # [B] bytes of this write that did not fit and were dropped
    start_ns: int  # [ns] serialization start of the first accepted byte
    end_ns: int  # [ns] serialization end of the last accepted byte (= start if none)


@dataclass(frozen=True, slots=True)
class UartStats:
    """Counters of one UART direction."""

    bytes_written: int  # [B] offered to write(), accepted or not
    bytes_accepted: int  # [B] taken into the transmit buffer
    bytes_dropped: int  # [B] lost to a full transmit buffer
    bytes_delivered: int  # [B] handed to the receiver by read()
    bytes_pending: int  # [B] accepted, not yet read (on the wire or waiting in rx)
    writes: int  # write() calls with at least one byte


@dataclass(slots=True)
class _Segment:
    """Accepted bytes of one write; byte i is readable at ``arrival(i)``.

    Without jitter the arrivals are ``first_ns + i·step_ns`` (step 0 in ideal mode);
    with jitter they are listed in ``arrivals_ns`` (non-decreasing).
    """

    data: bytes
    first_ns: int
    step_ns: int
    arrivals_ns: npt.NDArray[np.int64] | None = None
    pos: int = 0  # bytes already read

    def arrival(self, i: int) -> int:
        if self.arrivals_ns is not None:
            return int(self.arrivals_ns[i])
        return self.first_ns + i * self.step_ns

    def arrived(self, now_ns: int) -> int:
        """Number of bytes readable at ``now_ns``."""
        if self.arrivals_ns is not None:
            return int(np.searchsorted(self.arrivals_ns, now_ns, side="right"))
        if now_ns < self.first_ns:
            return 0
        if self.step_ns == 0:
            return len(self.data)
        return min(len(self.data), (now_ns - self.first_ns) // self.step_ns + 1)


class EmulatedUartLink:
    """One direction of a UART in virtual time, with a bounded transmit buffer.

    Transmit buffer: a byte occupies it from its write until its serialization ends, so
    at most ``tx_buffer_bytes`` bytes are unsent at any time; a write that does not fit
    keeps its head and drops (and counts) the tail, as an MCU DMA ring buffer does.

    Arrival: byte i of the stream is readable at ``end_i + latency_us + j_i`` where
    ``j_i`` is uniform on [0, jitter_us] (drawn in ns from the seeded generator) and the
    arrival times are made non-decreasing, so jitter never reorders bytes.

    ``ideal=True``: unlimited bandwidth and buffer, zero latency and jitter: a byte is
    readable at the instant it is written. Bytes are still counted against the per-tick
    budget, so an ideal run shows what the real line would have had to carry.

    ``tx`` and ``rx`` are the two HAL ends (:class:`~firmware_py.stm32.hal.SerialPort`).
    """

    def __init__(
        self,
        baud: int,
        *,
        bits_per_byte: int = UART_8N1_BITS_PER_BYTE,
        latency_us: int = 0,
        tx_buffer_bytes: int = DEFAULT_UART_TX_BUFFER,
        jitter_us: int = 0,
        seed: Seed = 0,
        ideal: bool = False,
        clock: Clock,
        tick_us: int = TICK_US,
        log_chunks: bool = True,
    ) -> None:
        self.baud = int_param("baud", baud, 1)
        self.bits_per_byte = int_param("bits_per_byte", bits_per_byte, 7, 13)
        self.latency_us = int_param("latency_us", latency_us, 0)
        self.tx_buffer_bytes = int_param("tx_buffer_bytes", tx_buffer_bytes, 1)
        self.jitter_us = int_param("jitter_us", jitter_us, 0)
        self.tick_us = int_param("tick_us", tick_us, 1)
        self.ideal = bool(ideal)
        self.byte_ns = uart_byte_time_ns(self.baud, self.bits_per_byte)  # [ns] per character
        self._latency_ns = self.latency_us * NS_PER_US
        self._jitter_ns = self.jitter_us * NS_PER_US
        self._tick_ns = self.tick_us * NS_PER_US
        self._clock = clock
        self._rng = np.random.default_rng(seed)
        self._log_chunks = log_chunks
        self._last_us = clock.micros()
        self._line_free_ns = 0  # [ns] end of the last accepted byte's serialization
        self._last_arrival_ns = 0  # [ns] arrival of the last accepted byte
        self._busy_ns = 0  # [ns] serialization time of every accepted byte
        self._segments: deque[_Segment] = deque()
        self._tick_bytes: dict[int, int] = {}
        self._chunks: list[UartChunk] = []
        self._written = 0
        self._accepted = 0
        self._dropped = 0
        self._delivered = 0
        self._writes = 0
        self.tx = UartTxEnd(self)
        self.rx = UartRxEnd(self)

    # -- time ---------------------------------------------------------------------------
    def _now_us(self) -> int:
        t = self._clock.micros()
        if t < self._last_us:
            raise LinkError(
                f"UART link clock went backwards from {self._last_us} µs to {t} µs: "
                "links need a monotonic clock"
            )
        self._last_us = t
        return t

    # -- transmit -----------------------------------------------------------------------
    def send(self, data: bytes) -> int:
        """Put ``data`` on the line at the current time; return the bytes accepted."""
        if not isinstance(data, bytes | bytearray | memoryview):
            raise FrameError(f"UART write takes bytes, not {type(data).__name__}")
        data = bytes(data)
        now_us = self._now_us()
        now_ns = now_us * NS_PER_US
        n = len(data)
        self._written += n
        if n == 0:
            return 0
        self._writes += 1
        b = self.byte_ns
        if self.ideal:
            k = n
            start = end = now_ns
            seg = _Segment(data, now_ns, 0)
            last_arrival = now_ns
            self._charge_ticks(now_ns, 0, k)
        else:
            unsent = ceil_div(self._line_free_ns - now_ns, b)
            free = self.tx_buffer_bytes - max(unsent, 0)
            k = min(n, max(free, 0))
            start = max(now_ns, self._line_free_ns)
            if k == 0:
                self._dropped += n
                if self._log_chunks:
                    self._chunks.append(UartChunk(now_us, b"", n, start, start))
                return 0
            end = start + k * b
            self._line_free_ns = end
            first = start + b + self._latency_ns  # end of the first byte + latency
            if self._jitter_ns:
                arrivals = first + b * np.arange(k, dtype=np.int64)
                arrivals += self._rng.integers(
                    0, self._jitter_ns, size=k, endpoint=True, dtype=np.int64
                )
                # Never before an earlier byte: jitter does not reorder.
                arrivals = np.maximum.accumulate(np.maximum(arrivals, self._last_arrival_ns))
                seg = _Segment(data[:k], first, b, arrivals)
                last_arrival = int(arrivals[-1])
            else:
                seg = _Segment(data[:k], first, b)
                last_arrival = first + (k - 1) * b
            self._charge_ticks(start, b, k)
        accepted = seg.data
        self._accepted += k
        self._dropped += n - k
        self._busy_ns += k * b
        self._last_arrival_ns = last_arrival
        self._segments.append(seg)
        if self._log_chunks:
            self._chunks.append(UartChunk(now_us, accepted, n - k, start, end))
        return k

    # -- receive ------------------------------------------------------------------------
    def receive(self, max_bytes: int = 4096) -> bytes:
        """Return the bytes readable now (arrival ≤ now), at most ``max_bytes``."""
        if type(max_bytes) is not int or max_bytes < 0:
            int_param("max_bytes", max_bytes, 0)
        now_ns = self._now_us() * NS_PER_US
        out: list[bytes] = []
        room = max_bytes
        segments = self._segments
        while segments and room > 0:
            seg = segments[0]
            arrived = seg.arrived(now_ns)
            take = min(arrived - seg.pos, room)
            if take > 0:
                out.append(seg.data[seg.pos : seg.pos + take])
                seg.pos += take
                room -= take
            if seg.pos == len(seg.data):
                segments.popleft()
            else:
                break  # later bytes of this segment (and every later segment) are not in yet
        result = b"".join(out)
        self._delivered += len(result)
        return result

    def next_arrival_ns(self) -> int | None:
        """Arrival time [ns] of the next unread byte, or None when nothing is pending."""
        if not self._segments:
            return None
        seg = self._segments[0]
        return seg.arrival(seg.pos)

    def _charge_ticks(self, start_ns: int, step_ns: int, k: int) -> None:
        # Byte i starts at start_ns + i·step_ns; count the starts falling in each tick.
        T = self._tick_ns
        if step_ns == 0:
            tick = start_ns // T
            self._tick_bytes[tick] = self._tick_bytes.get(tick, 0) + k
            return
        last_tick = (start_ns + (k - 1) * step_ns) // T
        for tick in range(start_ns // T, last_tick + 1):
            lo = max(0, ceil_div(tick * T - start_ns, step_ns))
            hi = min(k, ceil_div((tick + 1) * T - start_ns, step_ns))
            if hi > lo:
                self._tick_bytes[tick] = self._tick_bytes.get(tick, 0) + hi - lo

    # -- statistics ---------------------------------------------------------------------
    def stats(self) -> UartStats:
        """Snapshot of the counters."""
        return UartStats(
            bytes_written=self._written,
            bytes_accepted=self._accepted,
            bytes_dropped=self._dropped,
            bytes_delivered=self._delivered,
            bytes_pending=self._accepted - self._delivered,
            writes=self._writes,
        )

    @property
    def budget_bytes(self) -> int:
        """Whole bytes one tick can carry (115200 8N1, 20 ms → 230 B)."""
        return uart_budget_bytes(self.baud, self.bits_per_byte, self.tick_us)

    def tick_bytes(self) -> dict[int, int]:
        """Bytes whose serialization started in each tick, keyed by tick index.

        Tick k spans [k·tick_us, (k+1)·tick_us). Ticks with no byte are absent.
        """
        return dict(sorted(self._tick_bytes.items()))

    def bytes_in_tick(self, tick: int) -> int:
        """Bytes whose serialization started in ``tick`` (0 when none): O(1)."""
        return self._tick_bytes.get(tick, 0)

    def over_budget_ticks(self) -> dict[int, int]:
        """Ticks whose byte count exceeds :attr:`budget_bytes`, with their counts."""
        budget = self.budget_bytes
        return {k: v for k, v in sorted(self._tick_bytes.items()) if v > budget}

    def tick_utilization(self, tick: int) -> float:
        """Serialization time of the bytes started in ``tick`` over the tick length."""
        return self._tick_bytes.get(tick, 0) * self.byte_ns / self._tick_ns

    def utilization(self) -> float:
        """Fraction of [0, now] the line was busy.

        In ideal mode this is the offered load (it can exceed 1: the real line could not
        have carried it).
        """
        now_ns = self._now_us() * NS_PER_US
        if now_ns == 0:
            return 0.0
        busy = self._busy_ns
        if not self.ideal:
            busy -= max(0, self._line_free_ns - now_ns)  # still to serialize after now
        return busy / now_ns

    def drain_chunks(self) -> list[UartChunk]:
        """Return the writes logged since the last call, and forget them."""
        chunks, self._chunks = self._chunks, []
        return chunks


class UartTxEnd(SerialPort):
    """Transmit end of one UART direction: ``write`` feeds the line, ``read`` gets nothing."""

    def __init__(self, link: EmulatedUartLink) -> None:
        self.link = link

    def write(self, data: bytes) -> int:
        """Queue ``data``; return the bytes accepted (the rest is dropped and counted)."""
        return self.link.send(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        """A one-direction link carries nothing back: always ``b""``."""
        int_param("max_bytes", max_bytes, 0)
        return b""


class UartRxEnd(SerialPort):
    """Receive end of one UART direction."""

    def __init__(self, link: EmulatedUartLink) -> None:
        self.link = link

    def write(self, data: bytes) -> int:
        """Not possible on a receive end."""
        raise LinkError(
            "the receive end of a one-direction UART link cannot transmit: "
            "use UartPair for a full-duplex UART"
        )

    def read(self, max_bytes: int = 4096) -> bytes:
        """Return the bytes arrived by now, at most ``max_bytes``; never blocks."""
        return self.link.receive(max_bytes)


class UartEndpoint(SerialPort):
    """One end of a full-duplex UART: writes into one direction, reads from the other."""

    def __init__(self, tx_link: EmulatedUartLink, rx_link: EmulatedUartLink) -> None:
        self.tx_link = tx_link
        self.rx_link = rx_link

    def write(self, data: bytes) -> int:
        """Queue ``data``; return the bytes accepted (the rest is dropped and counted)."""
        return self.tx_link.send(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        """Return the bytes arrived by now, at most ``max_bytes``; never blocks."""
        return self.rx_link.receive(max_bytes)


class UartPair:
    """A full-duplex UART: two :class:`EmulatedUartLink` directions and two endpoints.

    ``a`` writes into ``a_to_b`` and reads ``b_to_a``; ``b`` the reverse. Both directions
    get the same parameters and independent jitter streams spawned from ``seed``; use
    :meth:`from_links` for asymmetric directions.
    """

    def __init__(
        self,
        baud: int,
        *,
        bits_per_byte: int = UART_8N1_BITS_PER_BYTE,
        latency_us: int = 0,
        tx_buffer_bytes: int = DEFAULT_UART_TX_BUFFER,
        jitter_us: int = 0,
        seed: Seed = 0,
        ideal: bool = False,
        clock: Clock,
        tick_us: int = TICK_US,
        log_chunks: bool = True,
    ) -> None:
        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        seed_ab, seed_ba = seq.spawn(2)
        links = [
            EmulatedUartLink(
                baud,
                bits_per_byte=bits_per_byte,
                latency_us=latency_us,
                tx_buffer_bytes=tx_buffer_bytes,
                jitter_us=jitter_us,
                seed=s,
                ideal=ideal,
                clock=clock,
                tick_us=tick_us,
                log_chunks=log_chunks,
            )
            for s in (seed_ab, seed_ba)
        ]
        self._wire(links[0], links[1])

    @classmethod
    def from_links(cls, a_to_b: EmulatedUartLink, b_to_a: EmulatedUartLink) -> UartPair:
        """Build a pair from two separately configured directions."""
        if a_to_b is b_to_a:
            raise LinkConfigError("a_to_b and b_to_a must be two different links")
        pair = cls.__new__(cls)
        pair._wire(a_to_b, b_to_a)
        return pair

    def _wire(self, a_to_b: EmulatedUartLink, b_to_a: EmulatedUartLink) -> None:
        self.a_to_b = a_to_b
        self.b_to_a = b_to_a
        self.a = UartEndpoint(a_to_b, b_to_a)
        self.b = UartEndpoint(b_to_a, a_to_b)
