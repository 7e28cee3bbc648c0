"""Emulated links in virtual time: one UART direction, a full-duplex UART pair, a CAN bus.

Every link reads the time from a shared :class:`~firmware_py.stm32.hal.Clock` (the
scheduler's :class:`~hil_bridge.scheduler.VirtualClock`) and evaluates itself lazily: a
write at time t is placed on the wire at once, a read at time t returns exactly what has
arrived by t. Nothing here reads the wall clock or starts a thread, and the only
randomness (UART jitter, CAN fault selection) comes from seeded
``numpy.random.Generator`` objects, so a run repeats bit for bit.

UART timing (protocols.timing): one character takes ``uart_byte_time_ns(baud, bits)`` ns
(86,806 ns at 115200 8N1), characters are sent back to back, and byte i of a burst
becomes readable at ``end of its serialization + latency + jitter``. Times are kept in
ns internally; the clock and the HAL speak µs.

CAN timing: a frame occupies the bus for ``can_frame_time_ns(dlc, bitrate)`` (worst-case
stuffing, intermission included); whenever the bus is idle the pending frame with the
lowest identifier wins arbitration; the frame reaches every other node at its end
(+ latency).
"""

from __future__ import annotations

import enum
import heapq
import operator
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from firmware_py.stm32.hal import CanPort, Clock, SerialPort
from hil_bridge.errors import FrameError, LinkConfigError, LinkError
from protocols.frames import CanFrame
from protocols.timing import (
    CAN_MAX_DLC,
    TICK_US,
    UART_8N1_BITS_PER_BYTE,
    can_budget_bits,
    can_frame_bits,
    can_frame_time_ns,
    uart_budget_bytes,
    uart_byte_time_ns,
)

__all__ = [
    "CAN_MAX_STD_ID",
    "BusFrame",
    "CanFault",
    "CanFilter",
    "CanNodeStats",
    "EmulatedCanBus",
    "EmulatedCanNode",
    "EmulatedUartLink",
    "FaultKind",
    "InjectedFault",
    "TrafficSource",
    "UartChunk",
    "UartEndpoint",
    "UartPair",
    "UartRxEnd",
    "UartStats",
    "UartTxEnd",
]

NS_PER_US = 1_000  # [ns/µs]
CAN_MAX_STD_ID = 0x7FF  # largest 11-bit identifier
DEFAULT_UART_TX_BUFFER = 1024  # [B] transmit ring buffer (an MCU DMA ring of 1 KiB)
DEFAULT_CAN_RX_FIFO = 16  # [frames] ISR-fed software queue; the bare bxCAN FIFO holds 3
BXCAN_TX_MAILBOXES = 3  # [frames] transmit mailboxes of an STM32 bxCAN

Seed = int | np.random.SeedSequence


def _int_param(name: str, value: object, minimum: int, maximum: int | None = None) -> int:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= minimum
    if ok and maximum is not None:
        ok = value <= maximum  # type: ignore[operator]
    if not ok:
        rng = f"{minimum}..{maximum}" if maximum is not None else f"≥ {minimum}"
        raise LinkConfigError(f"{name} = {value!r} is not allowed: expected an integer {rng}")
    return value  # type: ignore[return-value]


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


# ---------------------------------------------------------------------------------------
# UART
# ---------------------------------------------------------------------------------------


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
        self.baud = _int_param("baud", baud, 1)
        self.bits_per_byte = _int_param("bits_per_byte", bits_per_byte, 7, 13)
        self.latency_us = _int_param("latency_us", latency_us, 0)
        self.tx_buffer_bytes = _int_param("tx_buffer_bytes", tx_buffer_bytes, 1)
        self.jitter_us = _int_param("jitter_us", jitter_us, 0)
        self.tick_us = _int_param("tick_us", tick_us, 1)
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
            unsent = _ceil_div(self._line_free_ns - now_ns, b)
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
        _int_param("max_bytes", max_bytes, 0)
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
            lo = max(0, _ceil_div(tick * T - start_ns, step_ns))
            hi = min(k, _ceil_div((tick + 1) * T - start_ns, step_ns))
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
        _int_param("max_bytes", max_bytes, 0)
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


# ---------------------------------------------------------------------------------------
# CAN
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CanFilter:
    """Acceptance filter: a frame passes when ``id & can_mask == can_id & can_mask``."""

    can_id: int
    can_mask: int = CAN_MAX_STD_ID

    def accepts(self, arbitration_id: int) -> bool:
        """True if ``arbitration_id`` passes this filter."""
        return (arbitration_id & self.can_mask) == (self.can_id & self.can_mask)


@dataclass(frozen=True, slots=True)
class CanNodeStats:
    """Counters of one node on an emulated bus."""

    tx_frames: int  # frames transmitted on the bus (arbitration won, frame completed)
    tx_full: int  # send() refused because every mailbox was busy
    rx_frames: int  # frames stored in the rx FIFO
    rx_overruns: int  # frames lost to a full rx FIFO (bxCAN FOVR)
    rx_filtered: int  # frames rejected by the acceptance filters


@dataclass(frozen=True, slots=True)
class BusFrame:
    """One frame as it went over the bus (for recording and fault tests)."""

    start_ns: int  # [ns] start of frame (arbitration won)
    end_ns: int  # [ns] end of frame (intermission included)
    sender: str  # node name
    arbitration_id: int
    data: bytes  # payload as delivered (after any corruption)
    bits: int  # [bit] worst-case frame length charged to the bus
    faults: tuple[str, ...] = ()  # kinds of the faults applied, in order


class FaultKind(enum.Enum):
    """What an injected fault does to a selected frame."""

    DROP = "drop"  # no node receives it (the bus time is still used)
    CORRUPT = "corrupt"  # payload[byte_index] ^= xor_mask, delivered (CRC assumed to pass)
    DELAY = "delay"  # delivered delay_us later than its end of frame
    DUPLICATE = "duplicate"  # delivered twice, back to back in each rx FIFO


@dataclass(frozen=True, slots=True)
class CanFault:
    """A fault for :meth:`EmulatedCanBus.inject`.

    A completed frame is selected when every given condition holds: its end of frame
    is in [start_us, end_us), its identifier is in ``arbitration_ids`` (None: any), its
    sender is in ``senders`` (None: any), ``predicate(frame)`` is true (None: always),
    the fault has been applied fewer than ``max_count`` times (None: no limit), and a
    draw from the bus's seeded generator is below ``probability`` (no draw is made when
    the probability is 0 or 1). Faults are tried in injection order; a DROP ends the
    chain for that frame.
    """

    kind: FaultKind
    probability: float = 1.0
    arbitration_ids: frozenset[int] | None = None
    senders: frozenset[str] | None = None
    start_us: int = 0  # [µs]
    end_us: int | None = None  # [µs] exclusive; None: forever
    max_count: int | None = None
    predicate: Callable[[BusFrame], bool] | None = None
    delay_us: int = 0  # [µs] DELAY only
    byte_index: int = 0  # CORRUPT only: payload byte to flip
    xor_mask: int = 0xFF  # CORRUPT only: bits to flip

    def __post_init__(self) -> None:
        if not isinstance(self.kind, FaultKind):
            allowed = ", ".join(k.name for k in FaultKind)
            raise LinkConfigError(f"fault kind {self.kind!r} is not allowed: one of {allowed}")
        if not 0.0 <= self.probability <= 1.0:
            raise LinkConfigError(
                f"fault probability = {self.probability!r} is not allowed: expected 0..1"
            )
        _int_param("fault start_us", self.start_us, 0)
        if self.end_us is not None:
            _int_param("fault end_us", self.end_us, self.start_us)
        if self.max_count is not None:
            _int_param("fault max_count", self.max_count, 0)
        if self.kind is FaultKind.DELAY:
            _int_param("fault delay_us", self.delay_us, 1)
        if self.kind is FaultKind.CORRUPT:
            _int_param("fault byte_index", self.byte_index, 0, CAN_MAX_DLC - 1)
            _int_param("fault xor_mask", self.xor_mask, 1, 0xFF)


@dataclass(eq=False)
class InjectedFault:
    """Handle of an injected fault: how often it was applied; ``remove()`` disarms it."""

    fault: CanFault
    bus: EmulatedCanBus
    applied: int = 0
    active: bool = True

    def remove(self) -> None:
        """Stop applying this fault to frames ending after now."""
        self.bus._advance_to_now()  # frames that ended before now still get the fault
        self.active = False


@dataclass(slots=True, eq=False)  # one queued frame: identity is its equality
class _TxRequest:
    enqueue_ns: int
    seq: int
    node: EmulatedCanNode
    arbitration_id: int
    data: bytes


@dataclass(slots=True)
class _InFlight:
    req: _TxRequest
    start_ns: int
    end_ns: int
    bits: int


@dataclass(slots=True)
class _Source:
    node: EmulatedCanNode
    arbitration_id: int
    data: bytes
    period_ns: int
    next_ns: int
    emitted: int = 0


class EmulatedCanNode(CanPort):
    """A CAN controller attached to an :class:`EmulatedCanBus` (bxCAN-like).

    ``send`` takes one of ``tx_mailboxes`` mailboxes until the frame has been
    transmitted; with all mailboxes busy it returns False and counts ``tx_full``.
    Received frames pass the acceptance filters into an rx FIFO of ``rx_fifo_frames``;
    a frame arriving at a full FIFO is lost and counted (``rx_overruns``, FIFO locked
    mode: the newest frame is the one lost).
    """

    def __init__(
        self,
        bus: EmulatedCanBus,
        name: str,
        *,
        rx_fifo_frames: int,
        tx_mailboxes: int,
        filters: tuple[CanFilter, ...] | None,
        receives: bool = True,
    ) -> None:
        self.bus = bus
        self.name = name
        self.rx_fifo_frames = rx_fifo_frames
        self.tx_mailboxes = tx_mailboxes
        self.filters = filters
        self.receives = receives
        self._fifo: deque[CanFrame] = deque()
        self._inflight: list[tuple[int, int, CanFrame]] = []  # heap (arrival_ns, seq, frame)
        self._tx_busy = 0
        self.tx_frames = 0
        self.tx_full = 0
        self.rx_frames = 0
        self.rx_overruns = 0
        self.rx_filtered = 0

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Queue one frame; False (counted) when every transmit mailbox is busy."""
        return self.bus._send(self, arbitration_id, data)

    def recv(self) -> CanFrame | None:
        """Oldest frame in the rx FIFO, or None. Never blocks."""
        now_ns = self.bus._advance_to_now()
        self._absorb(now_ns)
        return self._fifo.popleft() if self._fifo else None

    def drain(self) -> list[CanFrame]:
        """Every frame in the rx FIFO now, oldest first, and empty it.

        The same frames as calling :meth:`recv` until None (nothing arrives while the
        FIFO is read at one instant), with one bus update instead of one per frame.
        """
        now_ns = self.bus._advance_to_now()
        self._absorb(now_ns)
        frames = list(self._fifo)
        self._fifo.clear()
        return frames

    def pending_rx(self) -> int:
        """Frames waiting in the rx FIFO now."""
        now_ns = self.bus._advance_to_now()
        self._absorb(now_ns)
        return len(self._fifo)

    def stats(self) -> CanNodeStats:
        """Snapshot of this node's counters (the bus is advanced to now first)."""
        self._absorb(self.bus._advance_to_now())
        return CanNodeStats(
            self.tx_frames, self.tx_full, self.rx_frames, self.rx_overruns, self.rx_filtered
        )

    def _accepts(self, arbitration_id: int) -> bool:
        return self.filters is None or any(f.accepts(arbitration_id) for f in self.filters)

    def _deliver(self, arrival_ns: int, seq: int, frame: CanFrame) -> None:
        if self.filters is not None and not self._accepts(frame.arbitration_id):
            self.rx_filtered += 1
            return
        heapq.heappush(self._inflight, (arrival_ns, seq, frame))

    def _absorb(self, now_ns: int) -> None:
        # Nothing leaves the FIFO between two calls into this node (or bus updates), so
        # moving the frames that arrived meanwhile now, in arrival order, gives the exact
        # overrun count.
        inflight = self._inflight
        while inflight and inflight[0][0] <= now_ns:
            _, _, frame = heapq.heappop(inflight)
            if len(self._fifo) >= self.rx_fifo_frames:
                self.rx_overruns += 1
            else:
                self._fifo.append(frame)
                self.rx_frames += 1


class TrafficSource:
    """Handle of a periodic frame source on an emulated bus (extra bus load)."""

    def __init__(self, source: _Source) -> None:
        self._source = source

    @property
    def node(self) -> EmulatedCanNode:
        """The transmit-only node the source sends from (its counters)."""
        return self._source.node

    @property
    def emitted(self) -> int:
        """Frames the source tried to send (refused ones included)."""
        return self._source.emitted


_INF = 1 << 62
# Arbitration: the lowest identifier wins; equal identifiers, the one queued first.
_arbitration_order = operator.attrgetter("arbitration_id", "seq")


class EmulatedCanBus:
    """A classic CAN bus (11-bit identifiers) shared by several nodes, in virtual time.

    Arbitration: whenever the bus is idle, the pending frame with the lowest identifier
    among those queued at or before that instant wins (equal identifiers: queued first
    wins). Frames queued at exactly the instant the bus goes idle all take part, since
    their SOFs coincide. Each frame occupies the bus for ``can_frame_time_ns(dlc,
    bitrate)``; at its end it is delivered to every other receiving node's rx FIFO
    after ``latency_us``, and the sender's mailbox is freed.

    ``ideal=True``: zero frame time and latency, no arbitration, mailboxes never fill;
    frames are delivered at send time. Bus load is still charged from frame lengths.

    Bus load per tick: a frame's worst-case bits are charged to the tick in which it
    started; :meth:`tick_load` divides by ``can_budget_bits(bitrate, tick_us)``.
    """

    def __init__(
        self,
        bitrate: int = 1_000_000,
        *,
        latency_us: int = 0,
        ideal: bool = False,
        clock: Clock,
        seed: Seed = 0,
        tick_us: int = TICK_US,
        log_frames: bool = True,
    ) -> None:
        self.bitrate = _int_param("bitrate", bitrate, 1)
        self.latency_us = _int_param("latency_us", latency_us, 0)
        self.tick_us = _int_param("tick_us", tick_us, 1)
        self.ideal = bool(ideal)
        self._latency_ns = 0 if self.ideal else self.latency_us * NS_PER_US
        self._tick_ns = self.tick_us * NS_PER_US
        self._clock = clock
        self._rng = np.random.default_rng(seed)
        self._log_frames = log_frames
        self._last_us = clock.micros()
        self._nodes: dict[str, EmulatedCanNode] = {}
        self._receivers: list[EmulatedCanNode] = []  # the nodes with an rx FIFO, attach order
        self._pending: list[_TxRequest] = []
        self._busy: _InFlight | None = None
        self._idle_since_ns = 0
        self._sources: list[_Source] = []
        self._faults: list[InjectedFault] = []
        self._tick_bits: dict[int, int] = {}
        self._frames: list[BusFrame] = []
        self._seq = 0
        self._busy_ns = 0
        self._advanced_ns = -1  # [ns] time of the last _advance (see _advance_to_now)
        self._frame_ns = [can_frame_time_ns(n, self.bitrate) for n in range(CAN_MAX_DLC + 1)]
        self._frame_bits = [can_frame_bits(n) for n in range(CAN_MAX_DLC + 1)]

    # -- wiring -------------------------------------------------------------------------
    def attach(
        self,
        name: str,
        rx_fifo_frames: int = DEFAULT_CAN_RX_FIFO,
        tx_mailboxes: int = BXCAN_TX_MAILBOXES,
        filters: Iterable[CanFilter | tuple[int, int]] | None = None,
    ) -> EmulatedCanNode:
        """Add a node; return its :class:`~firmware_py.stm32.hal.CanPort`.

        ``filters``: acceptance filters as :class:`CanFilter` or ``(can_id, can_mask)``
        pairs; a frame is kept if any filter accepts it; None accepts every frame.
        """
        return self._add_node(
            name,
            rx_fifo_frames=rx_fifo_frames,
            tx_mailboxes=tx_mailboxes,
            filters=filters,
            receives=True,
        )

    def add_traffic(
        self,
        name: str,
        arbitration_id: int,
        dlc: int,
        period_us: int,
        *,
        phase_us: int = 0,
        payload: bytes | None = None,
        tx_mailboxes: int = BXCAN_TX_MAILBOXES,
    ) -> TrafficSource:
        """Add a transmit-only node sending one frame every ``period_us`` from ``phase_us``.

        Extra load for overload scenarios (e.g. the 125 kbit/s bus). The payload is
        ``payload`` (length ``dlc``) or ``dlc`` zero bytes. A frame finding every mailbox
        busy is refused and counted in the node's ``tx_full``.
        """
        _int_param("dlc", dlc, 0, CAN_MAX_DLC)
        _check_frame(arbitration_id, bytes(dlc))
        _int_param("period_us", period_us, 1)
        _int_param("phase_us", phase_us, 0)
        data = bytes(dlc) if payload is None else bytes(payload)
        if len(data) != dlc:
            raise FrameError(f"traffic payload has {len(data)} bytes: expected dlc = {dlc}")
        node = self._add_node(
            name, rx_fifo_frames=0, tx_mailboxes=tx_mailboxes, filters=None, receives=False
        )
        now_ns = self._advance_to_now()
        period_ns = period_us * NS_PER_US
        first = phase_us * NS_PER_US
        if first < now_ns:
            first += _ceil_div(now_ns - first, period_ns) * period_ns
        src = _Source(node, arbitration_id, data, period_ns, first)
        self._sources.append(src)
        return TrafficSource(src)

    def _add_node(
        self,
        name: str,
        *,
        rx_fifo_frames: int,
        tx_mailboxes: int,
        filters: Iterable[CanFilter | tuple[int, int]] | None,
        receives: bool,
    ) -> EmulatedCanNode:
        if not isinstance(name, str) or not name:
            raise LinkConfigError(f"node name {name!r} is not allowed: a non-empty string")
        if name in self._nodes:
            raise LinkConfigError(
                f"node name {name!r} is already attached: names on one bus must be unique"
            )
        _int_param("rx_fifo_frames", rx_fifo_frames, 0 if not receives else 1)
        _int_param("tx_mailboxes", tx_mailboxes, 1)
        flt = None if filters is None else tuple(_as_filter(f) for f in filters)
        self._advance_to_now()  # a node attached now does not see frames that ended before
        node = EmulatedCanNode(
            self,
            name,
            rx_fifo_frames=rx_fifo_frames,
            tx_mailboxes=tx_mailboxes,
            filters=flt,
            receives=receives,
        )
        self._nodes[name] = node
        if receives:
            self._receivers.append(node)
        return node

    def inject(self, fault: CanFault) -> InjectedFault:
        """Arm ``fault`` (see :class:`CanFault` for how frames are selected)."""
        if not isinstance(fault, CanFault):
            raise LinkConfigError(f"inject takes a CanFault, not {type(fault).__name__}")
        self._advance_to_now()  # frames that ended before now are not affected
        handle = InjectedFault(fault, self)
        self._faults.append(handle)
        return handle

    @property
    def nodes(self) -> dict[str, EmulatedCanNode]:
        """Attached nodes by name (traffic sources included)."""
        return dict(self._nodes)

    # -- time ---------------------------------------------------------------------------
    def _advance_to_now(self) -> int:
        t = self._clock.micros()
        if t < self._last_us:
            raise LinkError(
                f"CAN bus clock went backwards from {self._last_us} µs to {t} µs: "
                "links need a monotonic clock"
            )
        self._last_us = t
        now_ns = t * NS_PER_US
        # A second pass at the same instant has nothing to do, whatever was sent or
        # attached since: frames queued and sources added at t_ns arbitrate or emit
        # strictly after t_ns (see _advance), and every completion ≤ t_ns is already done.
        if now_ns != self._advanced_ns:
            self._advance(now_ns)
            self._advanced_ns = now_ns
            # Frames that have arrived go into every rx FIFO now rather than at each node's
            # next read: nothing leaves a FIFO in between, so its contents and overrun count
            # are the same, and a node that never reads keeps no growing backlog.
            for node in self._receivers:
                node._absorb(now_ns)
        return now_ns

    def _advance(self, t_ns: int) -> None:
        # Events strictly before t_ns are final: completions at t_ns too (a frame ending
        # exactly now is readable now), but source emissions and arbitration at exactly
        # t_ns wait, so that frames sent by nodes at t_ns can still join that arbitration.
        pending = self._pending
        while True:
            busy = self._busy
            t_done = busy.end_ns if busy is not None else _INF
            t_src = min(s.next_ns for s in self._sources) if self._sources else _INF
            t_arb = _INF
            if busy is None and pending:
                # pending is in queue order (nodes queue at the current time, sources emit
                # in time order): its first request is the earliest queued
                t_arb = max(self._idle_since_ns, pending[0].enqueue_ns)
            if t_done <= t_ns and t_done <= t_src:
                self._complete()
            elif t_src < t_ns and t_src <= t_arb:
                self._emit(t_src)
            elif t_arb < t_ns:
                self._start(t_arb)
            else:
                return

    def _emit(self, t_src: int) -> None:
        for src in self._sources:
            if src.next_ns == t_src:
                src.emitted += 1
                self._enqueue(src.node, src.arbitration_id, src.data, t_src)
                src.next_ns += src.period_ns

    def _start(self, t_arb: int) -> None:
        win = min((p for p in self._pending if p.enqueue_ns <= t_arb), key=_arbitration_order)
        self._pending.remove(win)
        dlc = len(win.data)
        bits = self._frame_bits[dlc]
        self._busy = _InFlight(win, t_arb, t_arb + self._frame_ns[dlc], bits)
        self._charge(t_arb, bits)

    def _complete(self) -> None:
        busy = self._busy
        assert busy is not None
        self._busy = None
        self._idle_since_ns = busy.end_ns
        self._busy_ns += busy.end_ns - busy.start_ns
        req = busy.req
        req.node._tx_busy -= 1
        req.node.tx_frames += 1
        self._finish(req, busy.start_ns, busy.end_ns, busy.bits)

    def _charge(self, t_ns: int, bits: int) -> None:
        tick = t_ns // self._tick_ns
        self._tick_bits[tick] = self._tick_bits.get(tick, 0) + bits

    def _finish(self, req: _TxRequest, start_ns: int, end_ns: int, bits: int) -> None:
        data = req.data
        delay_ns = 0
        copies = 1
        applied: tuple[str, ...] = ()
        if self._faults:
            data, delay_ns, copies, applied = self._apply_faults(req, start_ns, end_ns, bits)
        arrival = end_ns + self._latency_ns + delay_ns
        if copies:
            frame = CanFrame(_ceil_div(arrival, NS_PER_US), req.arbitration_id, data)
            sender = req.node
            for node in self._receivers:
                if node is sender:
                    continue
                for _ in range(copies):
                    node._deliver(arrival, self._seq, frame)
                    self._seq += 1
        if self._log_frames:
            self._frames.append(
                BusFrame(start_ns, end_ns, req.node.name, req.arbitration_id, data, bits, applied)
            )

    def _apply_faults(
        self, req: _TxRequest, start_ns: int, end_ns: int, bits: int
    ) -> tuple[bytes, int, int, tuple[str, ...]]:
        """The armed faults on one completed frame: (payload as delivered, extra delay [ns],
        copies delivered, kinds applied in order)."""
        data = req.data
        delay_ns = 0
        copies = 1
        applied: list[str] = []
        probe = BusFrame(start_ns, end_ns, req.node.name, req.arbitration_id, data, bits)
        for handle in self._faults:
            if not handle.active or not self._selects(handle, probe):
                continue
            fault = handle.fault
            if fault.kind is FaultKind.CORRUPT and fault.byte_index >= len(data):
                continue  # no such payload byte: nothing to corrupt
            handle.applied += 1
            applied.append(fault.kind.value)
            if fault.kind is FaultKind.DROP:
                copies = 0
                break
            if fault.kind is FaultKind.CORRUPT:
                buf = bytearray(data)
                buf[fault.byte_index] ^= fault.xor_mask
                data = bytes(buf)
                probe = BusFrame(start_ns, end_ns, req.node.name, req.arbitration_id, data, bits)
            elif fault.kind is FaultKind.DELAY:
                delay_ns += fault.delay_us * NS_PER_US
            else:
                copies = 2
        return data, delay_ns, copies, tuple(applied)

    def _selects(self, handle: InjectedFault, frame: BusFrame) -> bool:
        f = handle.fault
        end_us = frame.end_ns // NS_PER_US
        if end_us < f.start_us or (f.end_us is not None and end_us >= f.end_us):
            return False
        if f.arbitration_ids is not None and frame.arbitration_id not in f.arbitration_ids:
            return False
        if f.senders is not None and frame.sender not in f.senders:
            return False
        if f.max_count is not None and handle.applied >= f.max_count:
            return False
        if f.predicate is not None and not f.predicate(frame):
            return False
        if f.probability >= 1.0:
            return True
        if f.probability <= 0.0:
            return False
        return bool(self._rng.random() < f.probability)

    # -- transmit -----------------------------------------------------------------------
    def _send(self, node: EmulatedCanNode, arbitration_id: int, data: bytes) -> bool:
        data = _check_frame(arbitration_id, data)
        now_ns = self._advance_to_now()
        return self._enqueue(node, arbitration_id, data, now_ns)

    def _enqueue(self, node: EmulatedCanNode, arbitration_id: int, data: bytes, t_ns: int) -> bool:
        if self.ideal:
            bits = self._frame_bits[len(data)]
            self._charge(t_ns, bits)
            node.tx_frames += 1
            req = _TxRequest(t_ns, self._seq, node, arbitration_id, data)
            self._seq += 1
            self._finish(req, t_ns, t_ns, bits)
            return True
        if node._tx_busy >= node.tx_mailboxes:
            node.tx_full += 1
            return False
        node._tx_busy += 1
        self._pending.append(_TxRequest(t_ns, self._seq, node, arbitration_id, data))
        self._seq += 1
        return True

    # -- statistics ---------------------------------------------------------------------
    @property
    def budget_bits(self) -> int:
        """Bit times in one tick (1 Mbit/s, 20 ms → 20,000)."""
        return can_budget_bits(self.bitrate, self.tick_us)

    def tick_bits(self) -> dict[int, int]:
        """Worst-case bits of the frames started in each tick, keyed by tick index."""
        self._advance_to_now()
        return dict(sorted(self._tick_bits.items()))

    def bits_in_tick(self, tick: int) -> int:
        """Worst-case bits of the frames started in ``tick`` so far (0 when none)."""
        self._advance_to_now()
        return self._tick_bits.get(tick, 0)

    def tick_load(self) -> dict[int, float]:
        """Bus load per tick: bits used / bits available."""
        budget = self.budget_bits
        return {k: v / budget for k, v in self.tick_bits().items()}

    def utilization(self) -> float:
        """Fraction of [0, now] the bus carried a frame (0 in ideal mode)."""
        now_ns = self._advance_to_now()
        if now_ns == 0:
            return 0.0
        busy = self._busy_ns
        if self._busy is not None:
            busy += now_ns - self._busy.start_ns
        return busy / now_ns

    def node_stats(self) -> dict[str, CanNodeStats]:
        """Counters of every node by name."""
        return {name: node.stats() for name, node in self._nodes.items()}

    def pending_frames(self) -> int:
        """Frames queued in mailboxes, waiting for the bus (the one on the bus excluded)."""
        self._advance_to_now()
        return len(self._pending)

    def drain_frames(self) -> list[BusFrame]:
        """Frames completed since the last call (bus order), and forget them."""
        self._advance_to_now()
        frames, self._frames = self._frames, []
        return frames


def _check_frame(arbitration_id: int, data: bytes | bytearray | Sequence[int]) -> bytes:
    if (
        isinstance(arbitration_id, bool)
        or not isinstance(arbitration_id, int)
        or not 0 <= arbitration_id <= CAN_MAX_STD_ID
    ):
        raise FrameError(
            f"CAN identifier {arbitration_id!r} is not allowed: 11-bit identifiers 0..0x7FF"
        )
    if not isinstance(data, bytes | bytearray | memoryview):
        raise FrameError(f"CAN payload must be bytes, not {type(data).__name__}")
    payload = bytes(data)
    if len(payload) > CAN_MAX_DLC:
        raise FrameError(
            f"CAN payload of {len(payload)} bytes is not allowed: classic CAN takes 0..8"
        )
    return payload


def _as_filter(f: CanFilter | tuple[int, int]) -> CanFilter:
    if isinstance(f, CanFilter):
        return f
    if isinstance(f, tuple) and len(f) == 2 and all(isinstance(v, int) for v in f):
        return CanFilter(f[0], f[1])
    raise LinkConfigError(
        f"CAN filter {f!r} is not allowed: a CanFilter or a (can_id, can_mask) pair"
    )
