"""Lockstep firmware-in-the-loop speed: the 100 s spiral (5,000 ticks), recording on.

Prints the wall time as a multiple of the calib yardstick (:mod:`calib`, measured in the
same process before and after) and the real-time factor (median of N runs), then one profiled run's
breakdown of where the time goes: the STM32 firmware tick (its control law separately),
the Jetson node, the plant's nodes (plant integration included), the links, the MAVLink and
CAN codecs, and the recording. Usage:
``python benchmarks/bench_fil.py [--runs 3] [--no-record] [--set k=v ...]``.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import tempfile
import time
from pathlib import Path

from calib import Yardstick

from hil_bridge import config
from hil_bridge.modes import lockstep

# (label, file substring, function name) of the cumulative times to report
PARTS = (
    ("STM32 firmware tick (app)", "stm32/app.py", "tick"),
    ("  control law (fixed point)", "stm32/binding.py", "tick"),
    ("Jetson node", "jetson/node.py", "tick"),
    ("plant nodes", "plant_node.py", "sample"),
    ("  plant integration", "sim_plant/plant.py", "_advance"),
    ("MAVLink encode", "mavlink_codec.py", "encode"),
    ("MAVLink receive", "mavlink_codec.py", "feed"),
    ("CAN receive (E2E)", "can_codec.py", "feed_raw"),
    ("CAN bus emulation", "ports/can_emulated.py", "_advance"),
    ("recording (MCAP, tlog, candump)", "recording/lockstep.py", "record_tick"),
)


def _run(scn: config.Config, record: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        lockstep.run(scn, None, Path(tmp) if record else None)
        return time.perf_counter() - t0


def main() -> None:
    """Run and print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-record", action="store_true")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    scn = config.load("spiral").with_overrides(["output.figures=false", *args.overrides])
    duration = config.run_duration_s(scn)
    record = not args.no_record
    yard = Yardstick()
    walls = [_run(scn, record) for _ in range(args.runs)]
    wall = statistics.median(walls)
    yard.finish()
    print(
        f"FIL lockstep spiral, {duration:g} s simulated, firmware={scn.firmware}, "
        f"actuators={scn.actuators}, recording {'on' if record else 'off'}"
    )
    print(yard.line())
    print(
        f"wall: {yard.multiple(wall)}, median of {args.runs} (min {min(walls):.2f} s, max "
        f"{max(walls):.2f} s); real-time factor {duration / wall:.1f}x on this machine"
    )
    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        prof.enable()
        lockstep.run(scn, None, Path(tmp) if record else None)
        prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values() if v)  # type: ignore[attr-defined]
    cumulative: dict[tuple[str, str], float] = {}
    for (path, _line, func), (_cc, _nc, _tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        for label, sub, name in PARTS:
            if sub in path and func == name:
                cumulative[(label, sub)] = cumulative.get((label, sub), 0.0) + ct
    run_total = max(
        ct
        for (_p, _l, f), (_a, _b, _c, ct, _d) in stats.stats.items()  # type: ignore[attr-defined]
        if f == "run_until"
    )
    print(
        f"where the time goes (one profiled run, {run_total:.2f} s under the profiler; "
        "cumulative, nested lines are part of the line above):"
    )
    for label, sub, _name in PARTS:
        t = cumulative.get((label, sub), 0.0)
        print(f"  {label:<34} {t:6.2f} s  {100 * t / run_total:5.1f} %")
    del total


if __name__ == "__main__":
    main()
