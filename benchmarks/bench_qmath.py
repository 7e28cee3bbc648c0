"""Time every fixed-point primitive of firmware_py.stm32.qmath: nanoseconds per call.

Run from the repository root: ``python benchmarks/bench_qmath.py [--number N] [--repeat R]``.
Each line is the best of R runs of N calls with representative operands (full-size int32
values, so Python's multi-digit integer paths are what is measured). The cmsisdsp Python
wrapper's own call cost is printed for comparison when the package is installed.
"""

from __future__ import annotations

import argparse
import sys
import timeit
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py.stm32 import qmath as qm

# name → statement; operands are typical magnitudes of the control law (Q9.22 angles,
# Q3.28 forces, products of two full int32 values).
CASES: dict[str, str] = {
    "sat32": "qm.sat32(123456789012)",
    "ssat": "qm.ssat(123456789, 24)",
    "wrap32": "qm.wrap32(5123456789)",
    "to_q": "qm.to_q(0.123456789, 22)",
    "from_q": "qm.from_q(-123456789, 22)",
    "c_div": "qm.c_div(-123456789, 1000)",
    "rshift_round": "qm.rshift_round(-1234567890123456, 31)",
    "q_mul": "qm.q_mul(1234567890, -987654321, 31)",
    "q_dot2": "qm.q_dot2(1234567890, -987654321, 55555555, 777777777, 31)",
    "q_mac": "qm.q_mac(10**15, 1234567890, -987654321)",
    "q_acc_round": "qm.q_acc_round(-1234567890123456, 28)",
    "q_add": "qm.q_add(2000000000, 1000000000)",
    "q_sub": "qm.q_sub(-2000000000, 1000000000)",
    "q_neg": "qm.q_neg(-2147483648)",
    "q_abs": "qm.q_abs(-123456789)",
    "q_rescale": "qm.q_rescale(123456789, 22, 29)",
    "q_div": "qm.q_div(123456789, 98765, 16)",
    "q_div (den 0, counted)": "qm.q_div(123456789, 0, 16, cnt, 0)",
    "isqrt_u64": "qm.isqrt_u64(1234567890123456789)",
    "isqrt_u64_digitwise": "qm.isqrt_u64_digitwise(1234567890123456789)",
    "q_sqrt": "qm.q_sqrt(1234567890, 21)",
    "arm_mult_q31": "qm.arm_mult_q31(1234567890, -987654321)",
    "arm_add_q31": "qm.arm_add_q31(2000000000, 1000000000)",
    "arm_sqrt_q31": "qm.arm_sqrt_q31(1234567890)",
    "arm_sin_cos_q31": "qm.arm_sin_cos_q31(-1234567890)",
    "sin_cos_q31": "qm.sin_cos_q31(-1234567890)",
    "sin_cos_rad_q": "qm.sin_cos_rad_q(-12345678, 22)",
    "tanh_q": "qm.tanh_q(-12345678, 22)",
    "pi_q": "qm.pi_q(22)",
    "wrap_pi_q": "qm.wrap_pi_q(-123456789, 22)",
    "unwrap_step": "qm.unwrap_step(13000000, 500000000, -13000000, 22)",
    "sat_clamp (in range)": "qm.sat_clamp(5, -10, 10, cnt, 0)",
    "sat_clamp (clamped)": "qm.sat_clamp(50, -10, 10, cnt, 0)",
    "count_event": "qm.count_event(cnt, 0)",
}

CMSIS_CASES: dict[str, str] = {
    "cmsisdsp.arm_sin_cos_q31": "dsp.arm_sin_cos_q31(x)",
    "cmsisdsp.arm_sqrt_q31": "dsp.arm_sqrt_q31(x)",
}


def ns_per_call(stmt: str, env: dict[str, object], number: int, repeat: int) -> float:
    """Best-of-``repeat`` time of ``number`` executions of ``stmt``, in ns per call."""
    best = min(timeit.repeat(stmt, globals=env, number=number, repeat=repeat))
    return best / number * 1e9


def main(argv: list[str] | None = None) -> int:
    """Print one line per primitive: name and ns per call."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=100_000, help="calls per run")
    parser.add_argument("--repeat", type=int, default=5, help="runs; the best is kept")
    args = parser.parse_args(argv)
    env: dict[str, object] = {"qm": qm, "cnt": [0]}
    print(f"{'primitive':28s} {'ns/call':>8s}")
    for name, stmt in CASES.items():
        print(f"{name:28s} {ns_per_call(stmt, env, args.number, args.repeat):8.0f}")
    try:
        import cmsisdsp
        import numpy as np
    except ImportError:
        return 0
    env_c: dict[str, object] = {"dsp": cmsisdsp, "x": np.int32(1234567890)}
    for name, stmt in CMSIS_CASES.items():
        print(f"{name:28s} {ns_per_call(stmt, env_c, args.number, args.repeat):8.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
