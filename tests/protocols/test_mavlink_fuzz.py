"""10⁵ mutated inputs through the STM32's MAVLink receiver (seeded, a few seconds)."""

from __future__ import annotations

from protocols.fuzz import MAV_MUTATIONS, MAV_SEMANTIC, mavlink_fuzz_stream
from protocols.mavlink_codec import DEFAULT_INITIAL_TIMESTAMP, stm32_receiver
from protocols.signing_time import SigningClock

N_INPUTS = 100_000


def test_fuzzed_stream_keeps_every_valid_frame_and_counts_every_bad_one() -> None:
    st = mavlink_fuzz_stream(N_INPUTS, seed=20_240_101)
    assert st.inputs == N_INPUTS
    assert set(st.by_kind) == {*MAV_MUTATIONS, "garbage", *MAV_SEMANTIC}
    rx = stm32_receiver(clock=SigningClock(DEFAULT_INITIAL_TIMESTAMP))
    # Fed in uneven chunks, as a UART driver delivers them; never raises.
    got: list[bytes] = []
    step = 4093
    for start in range(0, len(st.data), step):
        chunk = st.data[start : start + step]
        got += [g.frame for g in rx.feed(chunk, st.time_at(start + step))]
    # every valid frame, in order, nothing else (a forged prefix took none of them along)
    assert got == list(st.expected)
    c = rx.counters
    for kind in ("non_finite", "out_of_range", "unsigned", "wrong_target", "future"):
        assert getattr(c, kind) == st.exact[kind] > 0, kind
    # A frame cut short by exactly its last signature byte, when the next frame's magic
    # stands in for that byte, IS the original (replayed) frame: ≥, not =.
    assert c.replayed >= st.exact["replayed"]
    structural = c.dropped - sum(st.exact.values())
    assert structural >= st.min_frame_drops  # every mutation that kept its magic
    for kind in ("crc_error", "unknown_id", "bad_length", "bad_flags", "bad_signature"):
        assert getattr(c, kind) > 0, kind
    assert c.bytes_skipped > 0
    assert rx.pending_bytes < 10
