"""Allocation and PWM: µs per call, and saturation statistics over a recorded τ series.

Run from the repository root::

    python benchmarks/bench_allocation.py [--number N] [--repeat R]
    python benchmarks/bench_allocation.py --timeseries runs/spiral/timeseries.npz ...

The first form times the float golden ``allocate``, the fixed-point ``allocate_q`` on its
three code paths (command feasible; surge given up on an affine piece; a circle-limited
piece that needs the bisection) and ``pwm_frame``. The second replays the columns
``tau_u``, ``tau_w``, ``tau_r`` of each time series (``tasr-fil run`` output) through both
allocators, open loop, and prints how often each signal saturates. Wall-clock timing is
this script's purpose; the firmware code never reads a clock.
"""

from __future__ import annotations

import argparse
import sys
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py.stm32.allocation import (
    N_SAT_COUNTERS,
    SAT_HEAVE,
    SAT_SURGE,
    SAT_YAW,
    AllocParams,
    allocate,
    allocate_q,
    quantize_params,
)
from firmware_py.stm32.pwm import PwmMode, PwmParams, pwm_frame
from firmware_py.stm32.qmath import new_sat_counters, to_q

FF, MF = quantize_params().force_frac_bits, quantize_params().moment_frac_bits
TICK_S = 0.02  # [s] control period

CASES: dict[str, tuple[float, float, float]] = {
    "feasible (1.0, -1.0, 0.01)": (1.0, -1.0, 0.01),
    "surge given up (1.0, -1.5, 0)": (1.0, -1.5, 0.0),
    "circle piece (3.6, 1.3, 0)": (3.6, 1.3, 0.0),
}


def us_per_call(stmt: str, env: dict[str, object], number: int, repeat: int) -> float:
    """Best-of-``repeat`` time of ``number`` executions of ``stmt``, in µs per call."""
    return min(timeit.repeat(stmt, globals=env, number=number, repeat=repeat)) / number * 1e6


def bench(p: AllocParams, number: int, repeat: int) -> None:
    """Print µs per call of each entry point."""
    env: dict[str, object] = {
        "P": p,
        "Q": quantize_params(p),
        "allocate": allocate,
        "allocate_q": allocate_q,
        "pwm_frame": pwm_frame,
        "RUN": PwmMode.RUN,
        "PP": PwmParams(),
        "cnt": new_sat_counters(N_SAT_COUNTERS),
    }
    print(f"{'call':44s} {'µs/call':>8s}")
    for label, (tu, tw, tr) in CASES.items():
        env["f"] = (tu, tw, tr)
        env["q"] = (to_q(tu, FF), to_q(tw, FF), to_q(tr, MF))
        t_f = us_per_call("allocate(*f, P)", env, number, repeat)
        t_q = us_per_call("allocate_q(Q, *q, counters=cnt)", env, number, repeat)
        print(f"{'allocate     ' + label:44s} {t_f:8.1f}")
        print(f"{'allocate_q   ' + label:44s} {t_q:8.1f}")
    a = allocate_q(quantize_params(p), to_q(1.0, FF), to_q(-1.0, FF), to_q(0.01, MF))
    env["F"], env["g"] = a.F_q, a.gamma_q
    t_pwm = us_per_call("pwm_frame(F, g, RUN, PP)", env, number, repeat)
    print(f"{'pwm_frame    RUN':44s} {t_pwm:8.1f}")


def _longest_run(flags: np.ndarray) -> int:
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def saturation(p: AllocParams, path: Path) -> None:
    """Replay one time series through both allocators and print saturation statistics."""
    q = quantize_params(p)
    d = np.load(path)
    t, tu, tw, tr = d["t_s"], d["tau_u"], d["tau_w"], d["tau_r"]
    n = len(t)
    flags = np.zeros((n, 3), dtype=bool)
    err = np.zeros((n, 3))
    cnt = new_sat_counters(N_SAT_COUNTERS)
    for k in range(n):
        a = allocate(float(tu[k]), float(tw[k]), float(tr[k]), p)
        flags[k] = (a.sat_surge, a.sat_heave, a.sat_yaw)
        ach = (a.achieved.tau_u, a.achieved.tau_w, a.achieved.tau_r)
        err[k] = np.abs(np.subtract(ach, (tu[k], tw[k], tr[k])))
        allocate_q(q, to_q(tu[k], FF), to_q(tw[k], FF), to_q(tr[k], MF), counters=cnt)
    late = t >= 20.0
    anyf: np.ndarray = np.any(flags, axis=1)
    print(f"{path}: {n} ticks, {t[-1] + TICK_S:.0f} s, {p}")
    for label, sel in (("whole run", np.ones(n, dtype=bool)), ("t >= 20 s", late)):
        pct = 100 * flags[sel].mean(axis=0)
        print(
            f"  {label:10s} any {100 * anyf[sel].mean():5.1f} %  surge {pct[0]:5.1f} %  "
            f"heave {pct[1]:5.1f} %  yaw {pct[2]:5.1f} %"
        )
    print(
        f"  fixed-point counters: surge {cnt[SAT_SURGE]}, heave {cnt[SAT_HEAVE]}, "
        f"yaw {cnt[SAT_YAW]} (float: {flags.sum(axis=0).tolist()})"
    )
    print(
        f"  |achieved - command| mean / max: surge {err[:, 0].mean():.3f} / "
        f"{err[:, 0].max():.3f} N, heave {err[:, 1].mean():.4f} / {err[:, 1].max():.3f} N, "
        f"yaw {err[:, 2].mean():.2e} / {err[:, 2].max():.2e} N·m"
    )
    print(f"  longest saturated stretch {_longest_run(anyf) * TICK_S:.2f} s")


def main(argv: list[str] | None = None) -> int:
    """Time the entry points, or replay time series given with --timeseries."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=2_000, help="calls per run")
    parser.add_argument("--repeat", type=int, default=5, help="runs; the best is kept")
    parser.add_argument("--timeseries", type=Path, nargs="+", default=None, metavar="NPZ")
    parser.add_argument(
        "--heave-slack", type=float, default=AllocParams().heave_slack_n, help="ε [N]"
    )
    parser.add_argument("--surge-first", action="store_true", help="heave_over_surge=False")
    args = parser.parse_args(argv)
    p = AllocParams(heave_slack_n=args.heave_slack, heave_over_surge=not args.surge_first)
    if args.timeseries:
        for path in args.timeseries:
            saturation(p, path)
        return 0
    bench(p, args.number, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
