"""Closed-loop speed: the 100 s spiral (5,000 ticks), plant included.

Prints the wall time as a multiple of the calib yardstick (:mod:`calib`, measured in the
same process before and after) and the real-time factor of the whole closed loop (median
of N runs), and
the split between controller and plant, beside the paper's 0.701 s MATLAB figure for its
controller alone. It measures the code of the tree it is in. Usage:
``python benchmarks/bench_spiral.py [--runs 5] [--set k=v ...]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(1, str(Path(__file__).resolve().parents[1]))  # this tree's packages

from calib import Yardstick

from hil_bridge import assembly, config
from hil_bridge.commands import reproduce
from hil_bridge.modes import inprocess
from sim_plant.plant import Plant

PAPER_CONTROLLER_S = 0.701  # [s] paper Sec. 4, MATLAB 2015a on an i7 at 3.6 GHz


def main() -> None:
    """Run and print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    scn = config.load("spiral").with_overrides(["output.figures=false", *args.overrides])
    yard = Yardstick()
    walls = []
    result = None
    for _ in range(args.runs):
        result = inprocess.run(scn)
        walls.append(result.wall_s)
    assert result is not None
    wall = statistics.median(walls)
    duration = result.summary.as_dict()["duration_s"]
    print(
        f"scenario: spiral, {scn.controller}, firmware={scn.firmware}, "
        f"actuators={scn.actuators}, {result.summary.as_dict()['ticks']} ticks, {duration:g} s"
    )
    yard.finish()
    print(yard.line())
    print(
        f"closed loop (plant included): {yard.multiple(wall)}, median of {args.runs} runs "
        f"(min {min(walls):.3f} s, max {max(walls):.3f} s); real-time factor "
        f"{duration / wall:.0f}x on this machine"
    )
    print(
        f"paper, controller alone (MATLAB): {PAPER_CONTROLLER_S:.3f} s; "
        f"ratio ours/paper {wall / PAPER_CONTROLLER_S:.2f}"
    )

    inputs = reproduce.recorded_inputs(result)
    ctl = reproduce.time_controller(
        assembly.make_controller_params(scn).kind, inputs, repeats=args.runs
    )
    print(
        f"  controller alone (float golden model, recorded inputs): {yard.multiple(ctl)} "
        f"({1e6 * ctl / len(inputs):.1f} µs/tick)"
    )
    plant = Plant(
        assembly.make_plant_params(scn),
        (0.0, -1.5, 0.0, 0.785),
        assembly.make_disturbance(scn),
        substep_us=scn.plant.substep_us,
    )
    t0 = time.perf_counter()
    for _ in range(len(inputs)):
        plant.step(1.0, 0.5, 0.01, 20_000)
    plant_s = time.perf_counter() - t0
    print(
        f"  plant alone ({20_000 // scn.plant.substep_us} RK4 substeps a tick): "
        f"{yard.multiple(plant_s)} ({1e6 * plant_s / len(inputs):.1f} µs/tick)"
    )
    print(f"  rest (planner, sensors, recording): {max(0.0, wall - ctl - plant_s):.3f} s")


if __name__ == "__main__":
    main()
