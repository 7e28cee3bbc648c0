"""10⁵ mutated CAN inputs through a receiver of every DBC message (seeded, exact counts):
bit flips, wrong DLCs, unknown ids, out-of-range values with the next counter, repeats,
replays and a second sender's frames."""

from __future__ import annotations

from protocols.can_codec import CanReceiver
from protocols.fuzz import can_fuzz_stream

N_STEPS = 100_000


def test_fuzzed_can_stream_is_counted_exactly() -> None:
    st = can_fuzz_stream(N_STEPS, seed=7)
    assert st.inputs > 0.7 * N_STEPS
    rx = CanReceiver()
    decoded = [
        k
        for k, ((fid, data), t_us) in enumerate(zip(st.frames, st.times_us, strict=True))
        if rx.feed_raw(fid, data, t_us) is not None
    ]
    assert decoded == list(st.valid)
    t = rx.totals()
    got = {**t.as_dict(), "unknown_id": rx.unknown_id}
    assert got == st.expected
    assert all(v > 0 for v in st.expected.values()), st.expected  # every kind occurred
