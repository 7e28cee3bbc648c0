"""EmulatedUartLink and UartPair: serialization timing, buffer, ideal mode, statistics."""

from __future__ import annotations

import pytest

from hil_bridge.errors import LinkConfigError, LinkError
from hil_bridge.ports.uart_emulated import EmulatedUartLink, UartPair
from hil_bridge.scheduler import VirtualClock
from protocols.timing import uart_budget_bytes, uart_byte_time_ns

BAUD = 115_200  # [baud]
BYTE_NS = uart_byte_time_ns(BAUD)  # [ns] 86,806 at 8N1


def _ceil_us(t_ns: int) -> int:
    return -(-t_ns // 1000)


def make(**kw: object) -> tuple[VirtualClock, EmulatedUartLink]:
    clock = VirtualClock()
    kw.setdefault("tx_buffer_bytes", 4096)
    return clock, EmulatedUartLink(BAUD, clock=clock, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("latency_us", [0, 1500])
def test_230_bytes_fit_one_tick_231_do_not(latency_us: int) -> None:
    assert uart_budget_bytes(BAUD) == 230
    for n, all_in in ((230, True), (231, False)):
        clock, link = make(latency_us=latency_us)
        data = bytes(i % 256 for i in range(n))
        assert link.tx.write(data) == n
        clock.set(20_000 + latency_us)
        got = link.rx.read()
        assert (got == data) is all_in
        assert len(got) == (n if all_in else 230)


def test_byte_arrival_times_are_exact() -> None:
    latency_us = 37
    clock, link = make(latency_us=latency_us)
    n = 40
    link.tx.write(bytes(range(n)))
    for k in range(n):
        expected_ns = (k + 1) * BYTE_NS + latency_us * 1000
        assert link.next_arrival_ns() == expected_ns
        t_us = _ceil_us(expected_ns)
        clock.set(t_us - 1)
        assert link.rx.read() == b""  # one µs early: not there yet
        clock.set(t_us)
        assert link.rx.read() == bytes([k])
    assert link.next_arrival_ns() is None


def test_back_to_back_and_idle_gap() -> None:
    clock, link = make()
    link.tx.write(b"\x01" * 10)  # busy until 10 byte times = 868 µs
    clock.set(100)
    link.tx.write(b"\x02")  # queued behind: starts at 10 byte times, not at 100 µs
    assert link.next_arrival_ns() == BYTE_NS
    clock.set(_ceil_us(11 * BYTE_NS) - 1)
    assert link.rx.read() == b"\x01" * 10
    clock.set(_ceil_us(11 * BYTE_NS))
    assert link.rx.read() == b"\x02"
    clock.set(5_000)  # line idle since ~955 µs: the next byte starts at the write time
    link.tx.write(b"\x03")
    assert link.next_arrival_ns() == 5_000_000 + BYTE_NS


def test_tx_buffer_overflow_drops_tail_and_counts() -> None:
    clock, link = make(tx_buffer_bytes=64)
    data = bytes(range(100))
    assert link.tx.write(data) == 64
    chunk = link.drain_chunks()[0]
    assert (chunk.data, chunk.dropped) == (data[:64], 36)
    # At 869 µs the first 10 bytes are fully serialized: exactly 10 bytes of room.
    clock.set(869)
    assert link.tx.write(b"\xaa" * 20) == 10
    st = link.stats()
    assert (st.bytes_written, st.bytes_accepted, st.bytes_dropped) == (120, 74, 46)
    clock.set(1_000_000)
    assert link.rx.read() == data[:64] + b"\xaa" * 10
    assert link.stats().bytes_delivered == 74
    assert link.stats().bytes_pending == 0


def test_ideal_mode_is_instant_and_unbounded() -> None:
    clock, link = make(ideal=True, tx_buffer_bytes=8, latency_us=999, jitter_us=50)
    clock.set(12_345)
    data = bytes(range(256)) * 40
    assert link.tx.write(data) == len(data)
    assert link.rx.read(len(data)) == data  # same instant, no latency
    assert link.stats().bytes_dropped == 0
    assert link.tick_bytes() == {0: len(data)}  # still charged to the budget
    assert link.over_budget_ticks() == {0: len(data)}


def _arrivals(clock: VirtualClock, link: EmulatedUartLink, n: int) -> tuple[list[int], bytes]:
    times: list[int] = []
    out = b""
    for _ in range(n):
        t = link.next_arrival_ns()
        assert t is not None
        times.append(t)
        clock.set(max(clock.micros(), _ceil_us(t)))
        out += link.rx.read(1)
    return times, out


def test_jitter_is_seeded_bounded_and_never_reorders() -> None:
    n, jitter_us, latency_us = 200, 300, 20
    runs: dict[int, list[list[int]]] = {}
    for seed in (7, 7, 8):
        clock, link = make(jitter_us=jitter_us, latency_us=latency_us, seed=seed)
        data = bytes(i % 256 for i in range(n))
        link.tx.write(data)
        times, out = _arrivals(clock, link, n)
        assert out == data
        assert times == sorted(times)
        for k, t in enumerate(times):
            end = (k + 1) * BYTE_NS + latency_us * 1000
            assert end <= t <= end + jitter_us * 1000
        runs.setdefault(seed, []).append(times)
    assert runs[7][0] == runs[7][1]
    assert runs[7][0] != runs[8][0]


def test_per_tick_bytes_and_budget() -> None:
    clock, link = make()
    link.tx.write(b"x" * 100)
    clock.set(15_000)
    link.tx.write(b"y" * 100)
    # Second burst starts at 15 ms: bytes i with 15e6 + i·86806 < 20e6 → 58 in tick 0.
    assert link.tick_bytes() == {0: 158, 1: 42}
    assert link.over_budget_ticks() == {}
    assert link.tick_utilization(1) == pytest.approx(42 * BYTE_NS / 20e6)
    _, link2 = make()
    link2.tx.write(b"z" * 300)
    assert link2.tick_bytes() == {0: 231, 1: 69}  # 231 start before 20 ms (230.4 fit)
    assert link2.over_budget_ticks() == {0: 231}


def test_utilization() -> None:
    clock, link = make()
    assert link.utilization() == 0.0
    link.tx.write(b"u" * 115)
    clock.set(20_000)
    assert link.utilization() == pytest.approx(115 * BYTE_NS / 20e6)
    link.tx.write(b"u" * 1000)  # 1000 more bytes queued: only the serialized part counts
    clock.set(30_000)
    assert link.utilization() == pytest.approx((115 * BYTE_NS + 10e6) / 30e6)


def test_uart_pair_is_full_duplex() -> None:
    clock = VirtualClock()
    pair = UartPair(BAUD, latency_us=10, clock=clock)
    assert pair.a.write(b"ping") == 4
    assert pair.b.write(b"pong!") == 5
    clock.set(1_000)
    assert pair.b.read() == b"ping"
    assert pair.a.read() == b"pong!"
    assert pair.a_to_b.stats().bytes_delivered == 4
    assert pair.b_to_a.stats().bytes_delivered == 5


def test_uart_pair_from_links_and_jitter_streams_differ() -> None:
    clock = VirtualClock()
    pair = UartPair(BAUD, jitter_us=500, seed=3, clock=clock)
    for end in (pair.a, pair.b):
        end.write(bytes(50))
    ta, _ = _arrivals(clock, pair.a_to_b, 50)
    clock2 = VirtualClock()
    pair2 = UartPair(BAUD, jitter_us=500, seed=3, clock=clock2)
    pair2.b.write(bytes(50))
    tb, _ = _arrivals(clock2, pair2.b_to_a, 50)
    assert ta != tb  # independent streams per direction
    fast = EmulatedUartLink(1_000_000, clock=clock)
    slow = EmulatedUartLink(9_600, clock=clock)
    asym = UartPair.from_links(fast, slow)
    assert asym.a.tx_link is fast and asym.b.tx_link is slow
    with pytest.raises(LinkConfigError):
        UartPair.from_links(fast, fast)


def test_hal_ends_and_misuse() -> None:
    clock, link = make()
    assert link.tx.read() == b""
    with pytest.raises(LinkError, match="receive end"):
        link.rx.write(b"x")
    with pytest.raises(LinkError, match="bytes"):
        link.tx.write("text")  # type: ignore[arg-type]
    clock.set(100)
    link.tx.write(b"a")
    clock._t_us = 50  # simulate a broken clock
    with pytest.raises(LinkError, match="backwards"):
        link.rx.read()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"baud": 0}, "baud"),
        ({"baud": 115200, "tx_buffer_bytes": 0}, "tx_buffer_bytes"),
        ({"baud": 115200, "latency_us": -1}, "latency_us"),
        ({"baud": 115200, "jitter_us": 1.5}, "jitter_us"),
        ({"baud": 115200, "bits_per_byte": 3}, "bits_per_byte"),
    ],
)
def test_bad_parameters_are_refused(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(LinkConfigError, match=name):
        EmulatedUartLink(clock=VirtualClock(), **kwargs)  # type: ignore[arg-type]
