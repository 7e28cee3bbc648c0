"""10⁵ mutated CAN inputs through a receiver of every DBC message (seeded, exact counts)."""

from __future__ import annotations

from protocols.can_codec import CanReceiver
from protocols.fuzz import can_fuzz_stream

N_STEPS = 100_000


def test_fuzzed_can_stream_is_counted_exactly() -> None:
    st = can_fuzz_stream(N_STEPS, seed=7)
    assert st.inputs > 0.7 * N_STEPS
    rx = CanReceiver()
    decoded = [k for k, (fid, data) in enumerate(st.frames) if rx.feed_raw(fid, data) is not None]
    assert decoded == list(st.valid)
    t = rx.totals()
    got = {**t.as_dict(), "unknown_id": rx.unknown_id}
    assert got == st.expected
