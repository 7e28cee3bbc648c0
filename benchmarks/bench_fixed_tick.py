"""Cost of the fixed-point control tick: Python µs/tick, real-time factor, op count, M4 cycles.

Run from the repository root: ``python benchmarks/bench_fixed_tick.py [--repeat R]``.

1. µs per tick over the 100 s spiral (β = 5) recorded inputs: the integer core alone
   (``tick_q``), the in-process binding (HAL-edge conversions included) and the float64
   golden model, best of R runs.
2. The closed loop ``tasr-fil run spiral --set firmware=fixed`` (plant included): wall time
   and real-time factor.
3. Operations per tick, counted by wrapping the qmath primitives the control modules call
   (the wrappers exist only here), and the implied Cortex-M4 cycles at 168 MHz with the
   per-operation costs of :data:`CYCLES`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.signals import Measurement, Reference
from firmware_py.stm32 import control_q, leso_q, td_q
from firmware_py.stm32.binding import FixedControlLaw, measurement_q, params_q, reference_q
from firmware_py.stm32.control_q import ControlStateQ, tick_q
from firmware_py.tick import FloatFirmware
from hil_bridge import config
from hil_bridge.commands import reproduce
from hil_bridge.modes import inprocess

CPU_HZ = 168e6  # [Hz] STM32F4 core clock
TICK_S = 0.02  # [s] control period

# Cortex-M4 cycles per primitive call (ARMv7E-M: SMULL/SMLAL 1 cycle, SDIV 2-12, no
# integer square root; loads from flash with the ART accelerator ~1 wait state). The
# figures include the primitive's own shifts, compares and branches.
CYCLES: dict[str, tuple[float, str, str]] = {
    # name: (cycles, class, what the C does)
    "q_mac": (1, "multiply", "SMLAL: 64-bit multiply-accumulate"),
    "q_mul": (8, "multiply", "SMULL, 64-bit rounding add, shift pair, SSAT-style clamp"),
    "rshift_round": (4, "shift", "64-bit arithmetic shift with the rounding bit"),
    "sat_clamp": (4, "saturation", "two 64-bit compares, branch, counter increment"),
    "wrap_pi_q": (16, "divide", "SDIV (≤ 12) + MLS + fix-up compare"),
    "wrap32": (0, "modular", "free: int32 arithmetic wraps"),
    "isqrt_u64": (320, "square root", "digit-by-digit, 32 iterations of 64-bit ops"),
    "sin_cos_rad_q": (80, "table look-up", "SMULL to q31, 2 cubic Hermite evaluations, 4 loads"),
    "tanh_q": (12, "table look-up", "index, 2 loads, 1 multiply, rounding shift"),
}
GLUE_FACTOR = 2.0  # loads, stores, moves and branches of the glue code around the calls


def recorded_spiral() -> list[tuple[Measurement, Reference]]:
    """Inputs of the 100 s spiral at β = 5 (float closed loop, ideal sensors)."""
    scn = config.load("spiral").with_overrides(["beta=5", "output.figures=false"])
    return reproduce.recorded_inputs(inprocess.run(scn))


def best(fn: Callable[[], None], repeat: int) -> float:
    """Best wall time [s] of ``repeat`` runs."""
    t_best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best


def time_ticks(
    inputs: list[tuple[Measurement, Reference]], kind: ControllerKind, repeat: int
) -> dict[str, float]:
    """µs/tick of the integer core, the binding and the float model."""
    p = ControllerParams(kind=kind)
    pq = params_q(p)
    qin = [(measurement_q(m), reference_q(r)) for m, r in inputs]

    def core() -> None:
        s = ControlStateQ()
        for mq, rq in qin:
            s, _ = tick_q(pq, s, mq, rq)

    def binding() -> None:
        fw = FixedControlLaw(p)
        for m, r in inputs:
            fw.tick(m, r)

    def golden() -> None:
        fw = FloatFirmware(p)
        for m, r in inputs:
            fw.tick(m, r)

    n = len(inputs)
    return {
        name: best(f, repeat) / n * 1e6
        for name, f in (("core", core), ("binding", binding), ("float", golden))
    }


def tick_cycles(counts: Counter[str]) -> float:
    """Cortex-M4 cycles of the primitives in ``counts`` (without the glue factor)."""
    return sum(counts[name] * cyc for name, (cyc, _, _) in CYCLES.items())


def count_ops(
    inputs: list[tuple[Measurement, Reference]], kind: ControllerKind
) -> tuple[Counter[str], Counter[str]]:
    """Primitive calls of ``tick_q`` over the run, and those of its most expensive tick.

    Counting wrappers are installed in the control modules' namespaces for the run only.
    """
    counts: Counter[str] = Counter()
    saved: list[tuple[Any, str, Any]] = []

    def wrap(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def counted(*args: Any) -> Any:
            counts[name] += 1
            return fn(*args)

        return counted

    for module in (control_q, leso_q, td_q):
        for name in CYCLES:
            if hasattr(module, name):
                fn = getattr(module, name)
                saved.append((module, name, fn))
                setattr(module, name, wrap(name, fn))
    total: Counter[str] = Counter()
    worst: Counter[str] = Counter()
    try:
        pq = params_q(ControllerParams(kind=kind))
        s = ControlStateQ()
        for m, r in inputs:
            counts.clear()
            s, _ = tick_q(pq, s, measurement_q(m), reference_q(r))
            total.update(counts)
            if tick_cycles(counts) > tick_cycles(worst):
                worst = Counter(counts)
    finally:
        for module, name, fn in saved:
            setattr(module, name, fn)
    return total, worst


def main() -> int:
    """Print the three tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="best of R timing runs")
    args = ap.parse_args()
    inputs = recorded_spiral()
    n = len(inputs)
    print(f"spiral, β = 5, 100 s: {n} ticks (CPython {sys.version.split()[0]})\n")
    print(
        f"{'controller':14s} {'core µs/tick':>13s} {'binding µs/tick':>16s} {'float µs/tick':>14s}"
    )
    for kind in ControllerKind:
        t = time_ticks(inputs, kind, args.repeat)
        print(f"{kind.value:14s} {t['core']:13.1f} {t['binding']:16.1f} {t['float']:14.1f}")

    scn = config.load("spiral").with_overrides(["beta=5", "firmware=fixed", "output.figures=false"])
    res = inprocess.run(scn)
    dur = res.summary.as_dict()["duration_s"]
    print(
        f"\nclosed loop, firmware = fixed (plant included): {res.wall_s:.2f} s wall for "
        f"{dur:.0f} s simulated = {dur / res.wall_s:.0f}× real time"
    )

    for kind in ControllerKind:
        total, worst = count_ops(inputs, kind)
        print(f"\noperations per tick, {kind.value} (mean over {n} ticks, and the costliest tick):")
        print(
            f"  {'primitive':14s} {'class':14s} {'mean':>6s} {'worst':>6s} {'cyc/call':>8s}"
            f" {'mean cyc':>8s} {'worst cyc':>9s}"
        )
        by_class: Counter[str] = Counter()
        for name, (cyc, cls, _) in CYCLES.items():
            mean = total[name] / n
            by_class[cls] += worst[name]
            print(
                f"  {name:14s} {cls:14s} {mean:6.1f} {worst[name]:6d} {cyc:8.0f}"
                f" {mean * cyc:8.0f} {worst[name] * cyc:9.0f}"
            )
        for label, cycles in (("mean", tick_cycles(total) / n), ("worst", tick_cycles(worst))):
            glue = cycles * GLUE_FACTOR
            print(
                f"  {label:5s} tick: {cycles:5.0f} cycles in primitives, "
                f"×{GLUE_FACTOR:g} with glue = {glue:5.0f} cycles = "
                f"{glue / CPU_HZ * 1e6:5.1f} µs at 168 MHz "
                f"({100 * glue / CPU_HZ / TICK_S:.3f} % of the 20 ms tick)"
            )
        print(
            "  worst tick by class: " + ", ".join(f"{c} {k}" for c, k in sorted(by_class.items()))
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
