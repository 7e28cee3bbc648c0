"""Codec throughput: MAVLink encode/receive, CAN fast path against cantools.

Run: ``python benchmarks/bench_codecs.py [--n N] [--repeat R]``. Wall-clock timing is this
script's purpose; figures are µs per frame, best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from protocols.can_codec import (
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    CanReceiver,
    CanTransmitter,
    load_cantools_database,
    load_database,
)
from protocols.mavlink_codec import jetson_encoder, stm32_receiver
from protocols.mavlink_messages import Heartbeat
from protocols.mavlink_world import ReferenceSetpoint, position_target_from_reference


def best_us(fn: Callable[[], int], repeat: int) -> float:
    """Best wall time per item [µs] of ``fn`` (which returns how many items it did)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = fn()
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def main() -> None:
    """Print the benchmark table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=5000, help="frames per run")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    n = args.n

    refs = [
        position_target_from_reference(
            ReferenceSetpoint(k * 20_000, *([0.001 * (k % 1000)] * 11)), 1, 1
        )
        for k in range(n)
    ]

    def enc_signed() -> int:
        enc = jetson_encoder()
        for k, r in enumerate(refs):
            enc.encode(r, k * 20_000)
        return n

    enc = jetson_encoder()
    signed = b"".join(enc.encode(r, k * 20_000) for k, r in enumerate(refs))
    hb = b"".join(enc.encode(Heartbeat(18, 8, 0, 0, 4), 0) for _ in range(n))

    def rx_signed() -> int:
        assert len(stm32_receiver().feed(signed)) == n
        return n

    def rx_heartbeat() -> int:
        assert len(stm32_receiver().feed(hb)) == n
        return n

    db = load_database()
    cdb = load_cantools_database()
    rng = np.random.default_rng(1)
    pulses = [[int(p) for p in rng.integers(1100, 1900, size=18)] for _ in range(n // 5 + 1)]

    def can_pack() -> int:
        tx = CanTransmitter(db)
        for p in pulses:
            tx.pwm_frames(p)
        return 5 * len(pulses)

    tx = CanTransmitter(db)
    frames = [f for p in pulses for f in tx.pwm_frames(p)]

    def can_receive() -> int:
        rx = CanReceiver(db=db)
        for fid, data in frames:
            rx.feed_raw(fid, data)
        return len(frames)

    values = {"Pulse00": 1500, "Pulse01": 1500, "Pulse02": 1500, "Pulse03": 1500}

    def cantools_encode() -> int:
        for k in range(n):
            cdb.encode_message(
                "PWM_CMD_0", {**values, CRC_SIGNAL: 0, COUNTER_SIGNAL: k % 16}, scaling=False
            )
        return n

    def cantools_decode() -> int:
        for fid, data in frames[:n]:
            cdb.decode_message(fid, data, scaling=False, decode_choices=False)
        return min(n, len(frames))

    rows = [
        ("MAVLink encode SET_POSITION_TARGET_LOCAL_NED, signed", enc_signed),
        ("MAVLink receive SET_POSITION_TARGET_LOCAL_NED, signed", rx_signed),
        ("MAVLink receive HEARTBEAT, unsigned", rx_heartbeat),
        ("CAN pack PWM frame (fast path, E2E)", can_pack),
        ("CAN receive PWM frame (fast path, E2E + range)", can_receive),
        ("cantools encode_message PWM frame (no E2E)", cantools_encode),
        ("cantools decode_message PWM frame (no checks)", cantools_decode),
    ]
    print(f"{'codec operation':58s} {'µs/frame':>9s}")
    for name, fn in rows:
        print(f"{name:58s} {best_us(fn, args.repeat):9.2f}")


if __name__ == "__main__":
    main()
