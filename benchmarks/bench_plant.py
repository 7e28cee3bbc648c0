"""Plant speed: µs per RK4 substep and wall time to simulate 100 s (5,000 ticks × 10 substeps).

Run: ``python benchmarks/bench_plant.py``. Wall-clock timing is this script's purpose; the
plant itself never reads a clock. Each figure is the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

from sim_plant.disturbances import ConstantCurrent, Disturbance, Eq48Disturbance, GaussMarkov, Sum
from sim_plant.dynamics import PlantState, integrate
from sim_plant.params import PlantParams
from sim_plant.plant import Plant

TICK_US = 20_000  # [µs] control period
SUBSTEP_US = 2_000  # [µs] RK4 substep
TICKS = 5_000  # 100 s


def best_of(repeat: int, fn: Callable[[], object]) -> float:
    """Smallest wall time [s] of ``repeat`` calls."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_substep(disturbance: Disturbance, repeat: int) -> float:
    """µs per RK4 substep of the bare integrator (forcing precomputed)."""
    n = TICKS * TICK_US // SUBSTEP_US
    forcings = disturbance.forcing(0, SUBSTEP_US, n)
    taus = [(1.0, -0.5, 0.01)] * n
    s0 = PlantState(0.0, -1.5, 0.0, math.pi / 4, 0.1, 0.0, 0.0)
    p = PlantParams()
    return best_of(repeat, lambda: integrate(p, s0, taus, forcings, SUBSTEP_US * 1e-6)) / n * 1e6


def bench_ideal(make: Callable[[], Disturbance], repeat: int) -> float:
    """Wall time [s] of 100 s with ``Plant.step`` once per tick."""

    def run() -> None:
        plant = Plant(initial=(0.0, -1.5, 0.0, math.pi / 4), disturbance=make())
        for k in range(TICKS):
            plant.step(2.0 * math.sin(k * 0.01), -1.0, 0.01, TICK_US)

    return best_of(repeat, run)


def bench_pwm(make: Callable[[], Disturbance], repeat: int) -> float:
    """Wall time [s] of 100 s with ``Plant.step_pwm``, pulses changing every tick."""
    schedule = []
    for k in range(TICKS):
        jet = 1500 + round(300 * math.sin(0.05 * k))
        ankle = 1500 + round(150 * math.sin(0.03 * k))
        schedule.append([jet, 3000 - jet, jet, 3000 - jet] + [ankle] * 4 + [1500] * 10)

    def run() -> None:
        plant = Plant(initial=(0.0, -1.5, 0.0, math.pi / 4), disturbance=make())
        for pulses in schedule:
            plant.step_pwm(pulses, TICK_US)

    return best_of(repeat, run)


def main() -> None:
    """Print the figures."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5, help="runs per figure (best is kept)")
    repeat = ap.parse_args().repeat

    cases: dict[str, Callable[[], Disturbance]] = {
        "Eq. 48, β = 5": lambda: Eq48Disturbance(5.0),
        "Eq. 48 + current": lambda: Sum(Eq48Disturbance(5.0), ConstantCurrent(0.1, 0.05, 0.0)),
        "Eq. 48 + Gauss-Markov": lambda: Sum(Eq48Disturbance(5.0), GaussMarkov(0.2, 1.0, 7)),
    }
    print(f"RK4 substep {SUBSTEP_US} µs, {TICKS} ticks of {TICK_US} µs (100 s), best of {repeat}")
    still = bench_substep(Eq48Disturbance(5.0), repeat)
    current = bench_substep(cases["Eq. 48 + current"](), repeat)
    print(f"  integrator, still water : {still:6.2f} µs/substep")
    print(f"  integrator, with current: {current:6.2f} µs/substep")
    for name, make in cases.items():
        print(f"  100 s, Plant.step     , {name:22s}: {bench_ideal(make, repeat):6.3f} s")
    for name, make in cases.items():
        print(f"  100 s, Plant.step_pwm , {name:22s}: {bench_pwm(make, repeat):6.3f} s")


if __name__ == "__main__":
    main()
