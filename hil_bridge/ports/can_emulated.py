"""Emulated classic CAN bus in virtual time, and its bxCAN-like nodes.

The bus reads the time from a shared :class:`~firmware_py.stm32.hal.Clock` (the
scheduler's :class:`~hil_bridge.scheduler.VirtualClock`) and evaluates itself lazily: a
frame sent at time t joins the next arbitration, a read at time t returns exactly what has
arrived by t. Nothing here reads the wall clock or starts a thread, and the only
randomness (fault selection, :mod:`hil_bridge.ports.can_faults`) comes from a seeded
``numpy.random.Generator``, so a run repeats bit for bit.

Timing (protocols.timing): a frame occupies the bus for ``can_frame_time_ns(dlc,
bitrate)`` (worst-case stuffing, intermission included); whenever the bus is idle the
pending frame with the lowest identifier wins arbitration; the frame reaches every other
node at its end (+ latency).

Each node's receive path is the STM32F4's bxCAN: 14 filter banks (a 16-bit bank holds four
exact identifiers in list mode or two id/mask pairs in mask mode), each feeding one of two
hardware FIFOs of 3 mailboxes; a frame no filter accepts never enters a FIFO, and one that
finds its FIFO full is lost (FIFO-locked mode: FOVR, ``hw_overruns``). The FIFO-pending
interrupt moves each frame ``isr_latency_us`` after its arrival into the node's software
receive queue of ``rx_fifo_frames`` (lost when full: ``rx_overruns``), which the firmware
drains once per tick. So traffic the filters reject costs the node nothing, and what they
accept must fit the queue in a tick.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from firmware_py.stm32.hal import CanPort, Clock
from hil_bridge.errors import FrameError, LinkConfigError, LinkError
from hil_bridge.ports._common import (
    BXCAN_TX_MAILBOXES,
    CAN_MAX_STD_ID,
    DEFAULT_CAN_RX_FIFO,
    NS_PER_US,
    ceil_div,
    check_frame,
    int_param,
)
from hil_bridge.ports.can_faults import BusFrame, CanFault, InjectedFault, apply_faults
from hil_bridge.ports.can_filters import (
    BXCAN_FIFOS,
    BXCAN_FILTER_BANKS,
    CanFilter,
    as_filter,
    check_filters,
    filter_banks,
)
from hil_bridge.ports.can_traffic import TrafficSource
from protocols.frames import CanFrame
from protocols.timing import (
    CAN_MAX_DLC,
    TICK_US,
    can_budget_bits,
    can_frame_bits,
    can_frame_time_ns,
)

__all__ = [
    "BXCAN_FIFOS",
    "BXCAN_FIFO_DEPTH",
    "BXCAN_FILTER_BANKS",
    "BXCAN_TX_MAILBOXES",
    "CAN_MAX_STD_ID",
    "DEFAULT_CAN_RX_FIFO",
    "DEFAULT_ISR_LATENCY_US",
    "CanFilter",
    "CanNodeStats",
    "EmulatedCanBus",
    "EmulatedCanNode",
    "TrafficSource",
    "filter_banks",
]

Seed = int | np.random.SeedSequence


BXCAN_FIFO_DEPTH = 3  # [frames] mailboxes of each receive FIFO
# [µs] FIFO-pending interrupt: entry (12 cycles) and a handler copying one mailbox into the
# software queue, about 1–2 µs on a 168 MHz Cortex-M4; far less than the shortest frame
# (55 µs at 1 Mbit/s), so a FIFO holds one frame at a time unless interrupts are held off
DEFAULT_ISR_LATENCY_US = 2


@dataclass(frozen=True, slots=True)
class CanNodeStats:
    """Counters of one node on an emulated bus."""

    tx_frames: int  # frames transmitted on the bus (arbitration won, frame completed)
    tx_full: int  # send() refused because every mailbox was busy
    rx_frames: int  # frames stored in the software receive queue
    rx_overruns: int  # frames lost to a full software receive queue
    rx_filtered: int  # frames rejected by the acceptance filters
    hw_overruns: int = 0  # frames lost to a full hardware FIFO (bxCAN FOVR)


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
    """A CAN controller attached to an :class:`EmulatedCanBus` (an STM32F4 bxCAN).

    ``send`` takes one of ``tx_mailboxes`` mailboxes until the frame has been
    transmitted; with all mailboxes busy it returns False and counts ``tx_full``.
    A received frame that passes the acceptance filters (:meth:`set_filters`; None: all)
    enters its hardware FIFO (3 mailboxes; full: lost, ``hw_overruns``); the interrupt
    moves it ``isr_latency_us`` later into the software receive queue of
    ``rx_fifo_frames`` (full: lost, ``rx_overruns``: the newest frame is the one lost),
    which :meth:`recv` reads.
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
        isr_latency_us: int = DEFAULT_ISR_LATENCY_US,
    ) -> None:
        self.bus = bus
        self.name = name
        self.rx_fifo_frames = rx_fifo_frames
        self.tx_mailboxes = tx_mailboxes
        self._fifo_cache: dict[int, int | None] = {}  # id → the FIFO it enters (None: kept out)
        self.filters = filters
        self.receives = receives
        self.isr_latency_us = isr_latency_us
        self._isr_ns = 0 if bus.ideal else isr_latency_us * NS_PER_US  # ideal: no latency
        self._fifo: deque[CanFrame] = deque()  # the software receive queue
        # heaps: frames on their way (arrival_ns, seq, frame, hardware FIFO), frames in the
        # hardware FIFOs (drained_ns, seq, frame, FIFO)
        self._inflight: list[tuple[int, int, CanFrame, int]] = []
        self._hw: list[tuple[int, int, CanFrame, int]] = []
        self._hw_count = [0] * BXCAN_FIFOS
        self._tx_busy = 0
        self.tx_frames = 0
        self.tx_full = 0
        self.rx_frames = 0
        self.rx_overruns = 0
        self.rx_filtered = 0
        self.hw_overruns = 0

    @property
    def filters(self) -> tuple[CanFilter, ...] | None:
        """The acceptance filters (None: every frame is accepted)."""
        return self._filters

    @filters.setter
    def filters(self, filters: tuple[CanFilter, ...] | None) -> None:
        self._filters = filters
        self._fifo_cache = {}  # the filters decide again for every id

    def set_filters(self, filters: Sequence[tuple[int, int]] | Iterable[CanFilter]) -> None:
        """Configure the acceptance filters (as the firmware does at start-up): frames that
        end after now are filtered by them. Refused when they take more than the 14 banks."""
        self.bus._advance_to_now()
        self.filters = check_filters(tuple(as_filter(f) for f in filters))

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
            self.tx_frames,
            self.tx_full,
            self.rx_frames,
            self.rx_overruns,
            self.rx_filtered,
            self.hw_overruns,
        )

    def _fifo_of(self, arbitration_id: int) -> int | None:
        """The hardware FIFO the first accepting filter feeds, or None when none accepts
        (worked out once per id while the filters stay the same)."""
        cache = self._fifo_cache
        if arbitration_id in cache:
            return cache[arbitration_id]
        fifo: int | None = None
        if self._filters is None:
            fifo = 0
        else:
            for f in self._filters:
                if f.accepts(arbitration_id):
                    fifo = f.fifo
                    break
        cache[arbitration_id] = fifo
        return fifo

    def _deliver(self, arrival_ns: int, seq: int, frame: CanFrame) -> None:
        fifo = self._fifo_of(frame.arbitration_id)
        if fifo is None:
            self.rx_filtered += 1
            return
        heapq.heappush(self._inflight, (arrival_ns, seq, frame, fifo))

    def _isr(self, t_ns: int) -> None:
        """The FIFO-pending interrupt: every frame due by ``t_ns`` into the software queue."""
        hw = self._hw
        while hw and hw[0][0] <= t_ns:
            _, _, frame, fifo = heapq.heappop(hw)
            self._hw_count[fifo] -= 1
            if len(self._fifo) >= self.rx_fifo_frames:
                self.rx_overruns += 1
            else:
                self._fifo.append(frame)
                self.rx_frames += 1

    def _absorb(self, now_ns: int) -> None:
        # Nothing leaves the software queue between two calls into this node (or bus
        # updates), so moving the frames that arrived meanwhile now, in arrival order,
        # through the hardware FIFOs and the interrupt gives the exact overrun counts.
        inflight = self._inflight
        while inflight and inflight[0][0] <= now_ns:
            arrival, seq, frame, fifo = heapq.heappop(inflight)
            self._isr(arrival)  # the interrupt has emptied what was due before it
            if self._hw_count[fifo] >= BXCAN_FIFO_DEPTH:
                self.hw_overruns += 1
                continue
            self._hw_count[fifo] += 1
            heapq.heappush(self._hw, (arrival + self._isr_ns, seq, frame, fifo))
        self._isr(now_ns)


_INF = 1 << 62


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
        self.bitrate = int_param("bitrate", bitrate, 1)
        self.latency_us = int_param("latency_us", latency_us, 0)
        self.tick_us = int_param("tick_us", tick_us, 1)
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
        isr_latency_us: int = DEFAULT_ISR_LATENCY_US,
    ) -> EmulatedCanNode:
        """Add a node; return its :class:`~firmware_py.stm32.hal.CanPort`.

        ``filters``: acceptance filters as :class:`CanFilter` or ``(can_id, can_mask)``
        pairs; a frame is kept if any filter accepts it; None accepts every frame (the
        node can configure them later: :meth:`EmulatedCanNode.set_filters`).
        ``rx_fifo_frames``: its software receive queue; ``isr_latency_us``: how long after
        its arrival the interrupt moves a frame from the hardware FIFO into it.
        """
        return self._add_node(
            name,
            rx_fifo_frames=rx_fifo_frames,
            tx_mailboxes=tx_mailboxes,
            filters=filters,
            receives=True,
            isr_latency_us=isr_latency_us,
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
        int_param("dlc", dlc, 0, CAN_MAX_DLC)
        check_frame(arbitration_id, bytes(dlc))
        int_param("period_us", period_us, 1)
        int_param("phase_us", phase_us, 0)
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
            first += ceil_div(now_ns - first, period_ns) * period_ns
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
        isr_latency_us: int = DEFAULT_ISR_LATENCY_US,
    ) -> EmulatedCanNode:
        if not isinstance(name, str) or not name:
            raise LinkConfigError(f"node name {name!r} is not allowed: a non-empty string")
        if name in self._nodes:
            raise LinkConfigError(
                f"node name {name!r} is already attached: names on one bus must be unique"
            )
        int_param("rx_fifo_frames", rx_fifo_frames, 0 if not receives else 1)
        int_param("tx_mailboxes", tx_mailboxes, 1)
        int_param("isr_latency_us", isr_latency_us, 0)
        flt = None if filters is None else check_filters(tuple(as_filter(f) for f in filters))
        self._advance_to_now()  # a node attached now does not see frames that ended before
        node = EmulatedCanNode(
            self,
            name,
            rx_fifo_frames=rx_fifo_frames,
            tx_mailboxes=tx_mailboxes,
            filters=flt,
            receives=receives,
            isr_latency_us=isr_latency_us,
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
        # the lowest (identifier, queue order) among the frames queued by t_arb
        win: _TxRequest | None = None
        for p in self._pending:
            if p.enqueue_ns <= t_arb and (
                win is None
                or p.arbitration_id < win.arbitration_id
                or (p.arbitration_id == win.arbitration_id and p.seq < win.seq)
            ):
                win = p
        assert win is not None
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
            probe = BusFrame(start_ns, end_ns, req.node.name, req.arbitration_id, data, bits)
            data, delay_ns, copies, applied = apply_faults(self._faults, self._rng, probe)
        arrival = end_ns + self._latency_ns + delay_ns
        if copies:
            aid = req.arbitration_id
            frame = CanFrame(-(-arrival // NS_PER_US), aid, data)
            sender = req.node
            for node in self._receivers:
                if node is sender:
                    continue
                # each copy takes a sequence number, as _deliver's callers always did
                cache = node._fifo_cache
                fifo = cache[aid] if aid in cache else node._fifo_of(aid)
                if fifo is None:
                    node.rx_filtered += copies
                    self._seq += copies
                    continue
                for _ in range(copies):
                    heapq.heappush(node._inflight, (arrival, self._seq, frame, fifo))
                    self._seq += 1
        if self._log_frames:
            self._frames.append(
                BusFrame(start_ns, end_ns, req.node.name, req.arbitration_id, data, bits, applied)
            )

    # -- transmit -----------------------------------------------------------------------
    def _send(self, node: EmulatedCanNode, arbitration_id: int, data: bytes) -> bool:
        if not (
            type(data) is bytes
            and type(arbitration_id) is int
            and 0 <= arbitration_id <= CAN_MAX_STD_ID
            and len(data) <= CAN_MAX_DLC
        ):  # the usual frame needs no conversion; check_frame says what is wrong
            data = check_frame(arbitration_id, data)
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
