"""Fuzz throughput: 10⁶ mutated inputs through the MAVLink and CAN receivers.

Run: ``python benchmarks/bench_fuzz.py [--inputs N] [--seed S]``. Prints inputs/s and
checks what the test suite checks at 10⁵ (every valid frame delivered in order, exact
counts of the value/signing refusals). A mismatch is reported, not raised: at 10⁶ a
corrupted frame can pass the 16-bit MAVLink CRC by chance (≈ 1 in 65536 candidates).
"""

from __future__ import annotations

import argparse
import time

from protocols.can_codec import CanReceiver
from protocols.fuzz import can_fuzz_stream, mavlink_fuzz_stream
from protocols.mavlink_codec import stm32_receiver


def main() -> None:
    """Run both fuzzers and print throughput and the checks."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--inputs", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    t0 = time.perf_counter()
    st = mavlink_fuzz_stream(args.inputs, args.seed)
    t1 = time.perf_counter()
    rx = stm32_receiver()
    got = []
    for start in range(0, len(st.data), 4096):
        got += [g.frame for g in rx.feed(st.data[start : start + 4096])]
    t2 = time.perf_counter()
    c = rx.counters
    ok = got == list(st.expected)
    exact = all(getattr(c, k) == v for k, v in st.exact.items() if k != "replayed")
    print(
        f"MAVLink: {st.inputs} bad inputs + {len(st.expected)} valid frames, "
        f"{len(st.data) / 1e6:.1f} MB; build {t1 - t0:.1f} s, receive {t2 - t1:.1f} s "
        f"= {(st.inputs + len(st.expected)) / (t2 - t1):,.0f} inputs/s, "
        f"{len(st.data) / (t2 - t1) / 1e6:.2f} MB/s"
    )
    print(
        f"  valid frames delivered in order: {ok}; exact refusal counts: {exact}; "
        f"structural drops {c.dropped - sum(st.exact.values())} ≥ {st.min_frame_drops}"
    )
    print(f"  counters: {c.as_dict()}")

    t0 = time.perf_counter()
    cs = can_fuzz_stream(args.inputs, args.seed)
    t1 = time.perf_counter()
    crx = CanReceiver()
    decoded = [k for k, (fid, d) in enumerate(cs.frames) if crx.feed_raw(fid, d) is not None]
    t2 = time.perf_counter()
    got_c = {**crx.totals().as_dict(), "unknown_id": crx.unknown_id}
    print(
        f"CAN: {cs.inputs} bad + {len(cs.valid)} valid frames; build {t1 - t0:.1f} s, "
        f"receive {t2 - t1:.1f} s = {len(cs.frames) / (t2 - t1):,.0f} frames/s"
    )
    print(
        f"  valid frames delivered: {decoded == list(cs.valid)}; "
        f"exact counts: {got_c == cs.expected}"
    )


if __name__ == "__main__":
    main()
