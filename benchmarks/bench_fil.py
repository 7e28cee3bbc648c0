"""Lockstep firmware-in-the-loop speed: the 100 s spiral (5,000 ticks), recording on and off.

Prints the wall time of the run with the recording (MCAP, tlog, candump) and without it as
multiples of the calib yardstick (:mod:`calib`, measured in the same process before and
after) and the real-time factor (median of N runs each, the two kinds of run alternating),
then one profiled run's breakdown of where the time goes: the STM32 firmware tick (its
control law separately), the Jetson node, the plant's nodes (plant integration included),
the links, the MAVLink and CAN codecs, and the recording. It measures the code of the tree
it is in. Usage: ``python benchmarks/bench_fil.py [--runs 3] [--no-record | --record-only]
[--no-profile] [--set k=v ...]``.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(1, str(Path(__file__).resolve().parents[1]))  # this tree's packages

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
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--no-record", action="store_true", help="only the unrecorded run")
    which.add_argument("--record-only", action="store_true", help="only the recorded run")
    ap.add_argument("--no-profile", action="store_true", help="skip the profiled run")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    scn = config.load("spiral").with_overrides(["output.figures=false", *args.overrides])
    duration = config.run_duration_s(scn)
    modes = [True, False]
    if args.no_record:
        modes = [False]
    elif args.record_only:
        modes = [True]
    yard = Yardstick()
    walls: dict[bool, list[float]] = {m: [] for m in modes}
    for _ in range(args.runs):
        for record in modes:
            walls[record].append(_run(scn, record))
    yard.finish()
    print(
        f"FIL lockstep spiral, {duration:g} s simulated, firmware={scn.firmware}, "
        f"actuators={scn.actuators}"
    )
    print(yard.line())
    for record in modes:
        w = walls[record]
        wall = statistics.median(w)
        print(
            f"recording {'on ' if record else 'off'}: {yard.multiple(wall)}, median of "
            f"{args.runs} (min {min(w):.2f} s, max {max(w):.2f} s); real-time factor "
            f"{duration / wall:.1f}x on this machine"
        )
    if args.no_profile:
        return
    record = modes[0]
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
        f"where the time goes (one profiled run, recording {'on' if record else 'off'}, "
        f"{run_total:.2f} s under the profiler; cumulative, nested lines are part of the line "
        "above):"
    )
    for label, sub, _name in PARTS:
        t = cumulative.get((label, sub), 0.0)
        print(f"  {label:<34} {t:6.2f} s  {100 * t / run_total:5.1f} %")
    del total


if __name__ == "__main__":
    main()
