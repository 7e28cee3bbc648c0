"""Fuzz throughput and losses: 10⁶ inputs through each receiver, with the link rules on.

Run: ``python benchmarks/bench_fuzz.py [--inputs N] [--seed S]``. Three receivers:

- the STM32's MAVLink receiver (signing clock on, so the future check applies): structural
  mutations, garbage, and authentic frames it must refuse (bad values, unsigned, replayed,
  another session's, signed an hour ahead, a forged prefix whose CRC matches over the next
  signed frame);
- a CAN receiver of every DBC message: bit flips, wrong DLCs, unknown ids, out-of-range
  values with the next counter, repeats, replays, a second sender's frames;
- the actuator node's PWM verifier: spoofed commands before and after the genuine ones,
  replayed frames and sets, forged PWM_AUTH frames, garbage (``N / 2`` ticks, 2 attacks
  a tick).

It prints inputs/s, whether the exact counts hold, and the genuine frames lost under
attack (MAVLink, CAN: valid frames not delivered; PWM: genuine sets not applied, and sets
applied that are not genuine, which must be none). Any exception propagates: a run that
finishes had none. At 10⁶ a corrupted MAVLink frame can pass the 16-bit CRC by chance
(≈ 1 in 65536 candidates), which is why losses are counted, not asserted.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

from protocols.can_codec import CanReceiver, load_database
from protocols.fuzz import can_fuzz_stream, mavlink_fuzz_stream, pwm_fuzz_stream
from protocols.mavlink_codec import DEFAULT_INITIAL_TIMESTAMP, stm32_receiver
from protocols.secoc import PwmVerifier
from protocols.signing_time import SigningClock

CHUNK = 4093  # [B] fed at a time, as a UART driver delivers them
LOOKAHEAD = 8  # frames a delivered frame may be out of place by in the loss count


def lost(expected: Sequence[bytes], got: Sequence[bytes]) -> int:
    """Expected frames not delivered (``got`` matched in order, tolerating insertions)."""
    missing, j = 0, 0
    for e in expected:
        k = next((i for i in range(j, min(len(got), j + LOOKAHEAD)) if got[i] == e), None)
        if k is None:
            missing += 1
        else:
            j = k + 1
    return missing


def _pct(part: int, whole: int) -> str:
    return f"{100 * part / max(1, whole):.4f} %"


def bench_mavlink(n: int, seed: int) -> None:
    """The STM32's MAVLink receiver."""
    t0 = time.perf_counter()
    st = mavlink_fuzz_stream(n, seed)
    t1 = time.perf_counter()
    rx = stm32_receiver(clock=SigningClock(DEFAULT_INITIAL_TIMESTAMP))
    got: list[bytes] = []
    for start in range(0, len(st.data), CHUNK):
        chunk = st.data[start : start + CHUNK]
        got += [g.frame for g in rx.feed(chunk, st.time_at(start + CHUNK))]
    t2 = time.perf_counter()
    c = rx.counters
    exact = {k: (getattr(c, k), v) for k, v in st.exact.items()}
    missing = lost(st.expected, got)
    extra = len(got) - (len(st.expected) - missing)
    print(
        f"MAVLink: {st.inputs} bad inputs + {len(st.expected)} valid frames, "
        f"{len(st.data) / 1e6:.1f} MB; build {t1 - t0:.1f} s, receive {t2 - t1:.1f} s "
        f"= {(st.inputs + len(st.expected)) / (t2 - t1):,.0f} inputs/s, "
        f"{len(st.data) / (t2 - t1) / 1e6:.2f} MB/s"
    )
    print(
        f"  genuine frames lost under attack: {missing} of {len(st.expected)} "
        f"({_pct(missing, len(st.expected))}); frames delivered beyond them: {extra}"
    )
    print(f"  refusals (got, expected): {exact}; exceptions: 0")
    print(f"  counters: {c.as_dict()}")


def bench_can(n: int, seed: int) -> None:
    """A CAN receiver of every DBC message."""
    t0 = time.perf_counter()
    cs = can_fuzz_stream(n, seed)
    t1 = time.perf_counter()
    crx = CanReceiver()
    decoded = [
        k
        for k, ((fid, d), t_us) in enumerate(zip(cs.frames, cs.times_us, strict=True))
        if crx.feed_raw(fid, d, t_us) is not None
    ]
    t2 = time.perf_counter()
    got = {**crx.totals().as_dict(), "unknown_id": crx.unknown_id}
    valid = set(cs.valid)
    missing = len(valid - set(decoded))
    print(
        f"CAN: {cs.inputs} bad + {len(cs.valid)} valid frames; build {t1 - t0:.1f} s, "
        f"receive {t2 - t1:.1f} s = {len(cs.frames) / (t2 - t1):,.0f} frames/s"
    )
    print(
        f"  genuine frames lost under attack: {missing} of {len(cs.valid)} "
        f"({_pct(missing, len(cs.valid))}); bad frames taken: {len(set(decoded) - valid)}; "
        f"exact counts: {got == cs.expected}; exceptions: 0"
    )
    print(f"  counters: {got}")


def bench_pwm(n_ticks: int, seed: int) -> None:
    """The actuator node's PWM verifier."""
    t0 = time.perf_counter()
    st = pwm_fuzz_stream(n_ticks, seed)
    t1 = time.perf_counter()
    db = load_database()
    names = [m.name for m in db.authenticated_by("PWM_AUTH")]
    v = PwmVerifier(SigningClock(st.start), names)
    auth_id = db.message("PWM_AUTH").frame_id
    applied: list[tuple[tuple[int, tuple[int, ...]], ...]] = []
    for t_us, fid, data in st.frames:
        if fid == auth_id:
            got = v.verify_raw(fid, data, t_us)
            if got is not None:
                applied.append(tuple((d.frame_id, tuple(d.raw.values())) for d in got))
        else:
            v.offer_raw(fid, data, t_us)
    t2 = time.perf_counter()
    genuine = {tuple((fid, db.by_id[fid].unpack(data)) for fid, data in s) for s in st.genuine}
    foreign = sum(1 for a in applied if a not in genuine)
    missing = len(genuine - set(applied))
    print(
        f"PWM: {st.inputs} attack frames in {n_ticks} ticks ({len(st.frames)} frames); "
        f"build {t1 - t0:.1f} s, verify {t2 - t1:.1f} s = "
        f"{len(st.frames) / (t2 - t1):,.0f} frames/s"
    )
    print(
        f"  sets applied that are not genuine: {foreign}; genuine sets lost under attack: "
        f"{missing} of {n_ticks} ({_pct(missing, n_ticks)}); exceptions: 0"
    )
    print(f"  attacks: {st.by_kind}; verifier: {v.counters.as_dict()}")


def main() -> None:
    """Run the three fuzzers and print throughput, losses and the checks."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--inputs", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    bench_mavlink(args.inputs, args.seed)
    bench_can(args.inputs, args.seed)
    bench_pwm(args.inputs // 2, args.seed)


if __name__ == "__main__":
    main()
