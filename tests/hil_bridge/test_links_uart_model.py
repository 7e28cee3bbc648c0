"""EmulatedUartLink against a byte-by-byte reference model (hypothesis)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.ports.uart_emulated import EmulatedUartLink
from hil_bridge.scheduler import VirtualClock
from protocols.timing import uart_byte_time_ns


class ReferenceUart:
    """Plain per-byte model: unsent = bytes whose serialization ends after now."""

    def __init__(self, baud: int, cap: int, latency_us: int) -> None:
        self.byte_ns = uart_byte_time_ns(baud)
        self.cap = cap
        self.latency_ns = latency_us * 1000
        self.ends: list[int] = []
        self.starts: list[int] = []
        self.queue: list[tuple[int, int]] = []  # (arrival_ns, byte)
        self.dropped = 0

    def write(self, t_us: int, data: bytes) -> int:
        now = t_us * 1000
        unsent = sum(1 for e in self.ends if e > now)
        k = max(0, min(len(data), self.cap - unsent))
        for b in data[:k]:
            start = max(now, self.ends[-1] if self.ends else 0)
            self.starts.append(start)
            self.ends.append(start + self.byte_ns)
            self.queue.append((self.ends[-1] + self.latency_ns, b))
        self.dropped += len(data) - k
        return k

    def read(self, t_us: int, max_bytes: int) -> bytes:
        now = t_us * 1000
        out = bytearray()
        while self.queue and self.queue[0][0] <= now and len(out) < max_bytes:
            out.append(self.queue.pop(0)[1])
        return bytes(out)


ops = st.lists(
    st.tuples(
        st.integers(0, 3_000),  # [µs] time step before the operation
        st.booleans(),  # write (True) or read
        st.integers(0, 120),  # bytes to write / max bytes to read
    ),
    min_size=1,
    max_size=40,
)


@settings(max_examples=150, deadline=None)
@given(
    ops=ops,
    baud=st.sampled_from([9_600, 57_600, 115_200, 921_600]),
    cap=st.integers(1, 300),
    latency_us=st.integers(0, 2_000),
    tick_us=st.sampled_from([1_000, 3_333, 20_000]),
)
def test_link_matches_reference(
    ops: list[tuple[int, bool, int]], baud: int, cap: int, latency_us: int, tick_us: int
) -> None:
    clock = VirtualClock()
    link = EmulatedUartLink(
        baud, tx_buffer_bytes=cap, latency_us=latency_us, clock=clock, tick_us=tick_us
    )
    ref = ReferenceUart(baud, cap, latency_us)
    t = 0
    counter = 0
    for dt, is_write, n in ops:
        t += dt
        clock.set(t)
        if is_write:
            data = bytes((counter + i) % 256 for i in range(n))
            counter += n
            assert link.tx.write(data) == ref.write(t, data)
        else:
            assert link.rx.read(n) == ref.read(t, n)
    assert link.stats().bytes_dropped == ref.dropped
    ticks: dict[int, int] = {}
    for start in ref.starts:
        ticks[start // (tick_us * 1000)] = ticks.get(start // (tick_us * 1000), 0) + 1
    assert link.tick_bytes() == ticks
