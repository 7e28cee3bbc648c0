"""MCAP recording throughput: messages/s for telemetry-like and raw-byte messages.

Run: ``python benchmarks/bench_recording.py [--messages N] [--repeat R]``. Wall-clock
timing is this script's purpose; the recorder itself stamps simulated time only. Each
figure is the best of ``--repeat`` runs. Also times ``read_messages`` and ``recover``.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import tempfile
import time
from collections.abc import Callable
from typing import Any

from hil_bridge.recording import (
    UART_CHUNK_SCHEMA,
    Recorder,
    b64,
    read_messages,
    recover,
)

TICK_NS = 20_000_000  # [ns] one control tick
STATE_SCHEMA: dict[str, Any] = {
    "title": "tasr.FirmwareState",
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("x_e", "y_e", "z_e", "u_d", "r_d", "w_d")},
}


def best_of(repeat: int, fn: Callable[[], object]) -> float:
    """Smallest wall time [s] of ``repeat`` calls."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def state_message(k: int) -> dict[str, Any]:
    """A firmware-internals record of the size the closed loop writes each tick."""
    return {
        "x_e": k * 1e-4,
        "y_e": -k * 2e-4,
        "z_e": 0.001,
        "u_d": 0.41,
        "r_d": 0.2094,
        "w_d": -0.1,
        "tau": [1.2, -0.3, 0.01],
        "pwm": [1500 + k % 400] * 18,
        "leso_z": [0.1, 0.2, 0.3] * 3,
        "tick": k,
    }


def write_run(path: str, n: int, compression: str, kind: str) -> None:
    """Write ``n`` messages of ``kind`` ("state" or "uart") to ``path``."""
    payload = b64(bytes(range(65)))  # one SET_POSITION_TARGET_LOCAL_NED-sized chunk
    with Recorder(path, compression=compression) as rec:
        if kind == "state":
            rec.channel("/firmware/state", STATE_SCHEMA)
            for k in range(n):
                rec.write("/firmware/state", k * TICK_NS, state_message(k))
        else:
            rec.channel("/uart/jetson_to_stm32", UART_CHUNK_SCHEMA)
            for k in range(n):
                rec.write(
                    "/uart/jetson_to_stm32",
                    k * TICK_NS,
                    {"t_us": k * 20_000, "link": "j2s", "data": payload, "dropped": 0},
                )


def main() -> None:
    """Print messages/s for each message kind and compression, then read/recover speed."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--messages", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    n = args.messages
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mcap")
        for kind in ("state", "uart"):
            for compression in ("zstd", "lz4", "none"):
                dt = best_of(args.repeat, functools.partial(write_run, path, n, compression, kind))
                size = os.path.getsize(path)
                print(
                    f"write {kind:5s} {compression:4s}: {n / dt:10,.0f} msg/s  "
                    f"({dt * 1e6 / n:5.2f} µs/msg, {size / n:6.1f} B/msg on disk)"
                )
        write_run(path, n, "zstd", "state")
        dt = best_of(args.repeat, lambda: sum(1 for _ in read_messages(path)))
        print(f"read  state zstd: {n / dt:10,.0f} msg/s")
        out = os.path.join(tmp, "recovered.mcap")
        dt = best_of(args.repeat, lambda: recover(path, out))
        print(f"recover    zstd: {n / dt:10,.0f} msg/s")
        ticks_per_s = 1e6 / 20_000
        print(f"(a 50 Hz run writing 20 messages per tick needs {20 * ticks_per_s:,.0f} msg/s)")


if __name__ == "__main__":
    main()
