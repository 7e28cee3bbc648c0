"""The C primitives (firmware_c/src/qmath.c, cmsis_dsp.c, qmath.h) against qmath.py, bit for bit.

Every primitive is run on random int32/int64 operands plus the edges (0, ±1, the int32 and
int64 extremes, table nodes and their neighbours, every shift), and its result — and the
saturation counter it moves — must equal the Python specification's.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from firmware_py.stm32 import qmath as qm
from firmware_py.stm32.binding import edge_q

I32, I64, U32, U64 = ctypes.c_int32, ctypes.c_int64, ctypes.c_uint32, ctypes.c_uint64
INT = ctypes.c_int
P32 = ctypes.POINTER(ctypes.c_int32)
PU32 = ctypes.POINTER(ctypes.c_uint32)

SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "tasr_api_ssat": (I32, [I64, INT]),
    "tasr_api_sat32": (I32, [I64]),
    "tasr_api_wrap32": (I32, [I64]),
    "tasr_api_rshift_round": (I64, [I64, INT]),
    "tasr_api_q_mul": (I32, [I32, I32, INT]),
    "tasr_api_q_dot2": (I32, [I32, I32, I32, I32, INT]),
    "tasr_api_q_mac": (I64, [I64, I32, I32]),
    "tasr_api_q_acc_round": (I32, [I64, INT]),
    "tasr_api_q_add": (I32, [I32, I32]),
    "tasr_api_q_sub": (I32, [I32, I32]),
    "tasr_api_q_neg": (I32, [I32]),
    "tasr_api_q_abs": (I32, [I32]),
    "tasr_api_q_rescale": (I32, [I32, INT, INT]),
    "tasr_api_sat_clamp": (I32, [I64, I32, I32, PU32]),
    "tasr_api_arm_mult_q31": (I32, [I32, I32]),
    "q_div": (I32, [I32, I32, INT, PU32]),
    "q_isqrt_u64": (U32, [U64]),
    "q_sqrt": (I32, [I32, INT, PU32]),
    "q_sin_cos_q31": (None, [I32, P32, P32]),
    "q_sin_cos_rad": (None, [I32, INT, P32, P32]),
    "q_tanh": (I32, [I32, INT]),
    "q_pi": (I32, [INT]),
    "q_wrap_pi": (I32, [I64, INT]),
    "q_unwrap_step": (I32, [I32, I32, I32, INT, PU32]),
    "arm_sqrt_q31": (INT, [I32, P32]),
    "arm_sin_cos_q31": (None, [I32, P32, P32]),
    "tasr_edge_q": (I32, [ctypes.c_float, INT, PU32]),
}

RNG_SEED = 20240  # [-] the inputs of every test are fixed
N_RANDOM = 3000


@pytest.fixture(scope="module")
def c(clib: ctypes.CDLL) -> ctypes.CDLL:
    for name, (restype, argtypes) in SIGNATURES.items():
        fn = getattr(clib, name)
        fn.restype = restype
        fn.argtypes = argtypes
    return clib


def int32s(n: int = N_RANDOM, seed: int = 0) -> list[int]:
    """Random int32 values plus the edges, with magnitudes spread over every bit length."""
    rng = np.random.default_rng([RNG_SEED, seed])
    full = rng.integers(qm.INT32_MIN, qm.INT32_MAX, size=n, endpoint=True)
    bits = rng.integers(0, 32, size=n)
    small = full >> (31 - bits)
    edges = [0, 1, -1, 2, -2, qm.INT32_MAX, qm.INT32_MIN, qm.INT32_MAX - 1, qm.INT32_MIN + 1]
    return edges + [int(v) for v in full] + [int(v) for v in small]


def int64s(n: int = N_RANDOM, seed: int = 0) -> list[int]:
    rng = np.random.default_rng([RNG_SEED, 100 + seed])
    hi = rng.integers(qm.INT32_MIN, qm.INT32_MAX, size=n, endpoint=True, dtype=np.int64)
    lo = rng.integers(0, 2**32, size=n, dtype=np.int64)
    shifts = rng.integers(0, 33, size=n)
    vals = [
        int((int(h) << 32 | int(lo_)) >> int(s)) for h, lo_, s in zip(hi, lo, shifts, strict=True)
    ]
    return [0, 1, -1, qm.INT64_MAX, qm.INT64_MIN, qm.INT64_MAX - 1, qm.INT64_MIN + 1, *vals]


def pairs(seed: int) -> Iterator[tuple[int, int]]:
    a, b = int32s(seed=seed), int32s(seed=seed + 1)
    yield from zip(a, b, strict=True)


def check(name: str, got: Callable[..., int], want: Callable[..., int], cases: Any) -> None:
    bad = [(args, got(*args), want(*args)) for args in cases if got(*args) != want(*args)]
    assert bad[:5] == [], f"{name}: {len(bad)} mismatches"


def test_saturation_and_wrap(c: ctypes.CDLL) -> None:
    xs = int64s(seed=1)
    check("sat32", c.tasr_api_sat32, qm.sat32, [(x,) for x in xs])
    check("wrap32", c.tasr_api_wrap32, qm.wrap32, [(x,) for x in xs])
    check("ssat", c.tasr_api_ssat, qm.ssat, [(x, b) for x in xs[:500] for b in (1, 8, 16, 31, 32)])


def test_rshift_round_every_shift(c: ctypes.CDLL) -> None:
    xs = int64s(500, seed=2)
    check(
        "rshift_round",
        c.tasr_api_rshift_round,
        qm.rshift_round,
        [(x, n) for x in xs for n in range(64)],
    )


def test_products_and_sums(c: ctypes.CDLL) -> None:
    ab = list(pairs(3))
    shifts = [0, 1, 15, 23, 30, 31, 32, 48, 62, 63]
    check("q_mul", c.tasr_api_q_mul, qm.q_mul, [(a, b, s) for a, b in ab[:600] for s in shifts])
    cd = list(pairs(5))
    quads = [(a, b, x, y, s) for (a, b), (x, y) in zip(ab, cd, strict=True) for s in (0, 1, 31, 63)]
    quads.append((qm.INT32_MIN,) * 4 + (0,))
    quads.append((qm.INT32_MIN,) * 4 + (1,))
    check("q_dot2", c.tasr_api_q_dot2, qm.q_dot2, quads)
    accs = int64s(seed=6)
    check(
        "q_mac",
        c.tasr_api_q_mac,
        qm.q_mac,
        [(acc, a, b) for acc, (a, b) in zip(accs, ab, strict=False)],
    )
    check(
        "q_acc_round",
        c.tasr_api_q_acc_round,
        qm.q_acc_round,
        [(acc, s) for acc in accs[:500] for s in (1, 8, 23, 31, 45, 63)],
    )
    check("q_add", c.tasr_api_q_add, qm.q_add, ab)
    check("q_sub", c.tasr_api_q_sub, qm.q_sub, ab)
    check("q_neg", c.tasr_api_q_neg, qm.q_neg, [(a,) for a, _ in ab])
    check("q_abs", c.tasr_api_q_abs, qm.q_abs, [(a,) for a, _ in ab])
    check("arm_mult_q31", c.tasr_api_arm_mult_q31, qm.arm_mult_q31, ab)
    check(
        "q_rescale",
        c.tasr_api_q_rescale,
        qm.q_rescale,
        [(a, f, t) for a, _ in ab[:300] for f in (0, 16, 23, 31) for t in (0, 21, 23, 31)],
    )


def _counted(fn: Callable[..., int], *args: int) -> tuple[int, int]:
    counter = ctypes.c_uint32(0)
    return fn(*args, ctypes.byref(counter)), counter.value


def _py_counted(fn: Callable[..., int], *args: int) -> tuple[int, int]:
    counters = [0]
    return fn(*args, counters, 0), counters[0]


def test_division_and_roots(c: ctypes.CDLL) -> None:
    ab = list(pairs(7))
    cases = [(a, b, f) for a, b in ab[:800] for f in (0, 1, 16, 23, 31)]
    cases += [(a, 0, 10) for a in (5, -5, 0)] + [(qm.INT32_MIN, -1, 0), (qm.INT32_MIN, 1, 31)]
    bad = [x for x in cases if _counted(c.q_div, *x) != _py_counted(qm.q_div, *x)]
    assert bad[:5] == []
    roots = [(a, f) for a, _ in ab[:800] for f in (0, 5, 23, 31)]
    bad_roots = [x for x in roots if _counted(c.q_sqrt, *x) != _py_counted(qm.q_sqrt, *x)]
    assert bad_roots[:5] == []
    xs = [abs(x) for x in int64s(seed=8)] + [2**64 - 1, 2**62, 2**62 - 1, 3, 4, 15, 16]
    check("isqrt_u64", c.q_isqrt_u64, math.isqrt, [(x,) for x in xs])


def test_arm_sqrt_q31(c: ctypes.CDLL) -> None:
    xs = int32s(seed=9) + [1 << k for k in range(31)] + [(1 << k) - 1 for k in range(1, 32)]

    def got(x: int) -> tuple[int, int]:
        out = ctypes.c_int32(0)
        status = c.arm_sqrt_q31(x, ctypes.byref(out))
        return status, out.value

    bad = [x for x in xs if got(x) != qm.arm_sqrt_q31(x)]
    assert bad[:5] == []


def _sc(fn: Callable[..., None], *args: int) -> tuple[int, int]:
    s, k = ctypes.c_int32(), ctypes.c_int32()
    fn(*args, ctypes.byref(s), ctypes.byref(k))
    return s.value, k.value


def _angles() -> list[int]:
    nodes = [qm.wrap32((i << 23) + d) for i in range(512) for d in (0, 1, -1, 2**22, 2**23 - 1)]
    defect = list(range(-(2**30) - 2**23, -(2**30) + 2**23, 2**16))  # CMSIS's -90° defect
    return nodes + defect + int32s(seed=10)


def test_sin_cos_kernels(c: ctypes.CDLL) -> None:
    xs = _angles()
    bad = [x for x in xs if _sc(c.arm_sin_cos_q31, x) != qm.arm_sin_cos_q31(x)]
    assert bad[:5] == []
    bad = [x for x in xs if _sc(c.q_sin_cos_q31, x) != qm.sin_cos_q31(x)]
    assert bad[:5] == []


def test_sin_cos_rad_and_tanh(c: ctypes.CDLL) -> None:
    xs = int32s(2000, seed=11)
    cases = [(x, f) for x in xs for f in (0, 22, 23, 29, 31)]
    bad = [x for x in cases if _sc(c.q_sin_cos_rad, *x) != qm.sin_cos_rad_q(*x)]
    assert bad[:5] == []
    check("tanh_q", c.q_tanh, qm.tanh_q, [(x, f) for x in xs for f in (0, 4, 8, 21, 26, 31)])


def test_angles(c: ctypes.CDLL) -> None:
    check("pi_q", c.q_pi, qm.pi_q, [(f,) for f in range(30)])
    xs = int64s(seed=12)
    wide = [x for x in xs if abs(x) < 2**40] + int32s(seed=13)
    check(
        "wrap_pi_q", c.q_wrap_pi, qm.wrap_pi_q, [(x, f) for x in wide for f in (0, 22, 23, 28, 29)]
    )
    a, b, d = int32s(seed=14), int32s(seed=15), int32s(seed=16)
    cases = [(p, q, r, f) for p, q, r in zip(a, b, d, strict=True) for f in (22, 28)]

    def py(p: int, q: int, r: int, f: int) -> tuple[int, int]:
        counters = [0]
        return qm.unwrap_step(p, q, r, f, counters=counters, index=0), counters[0]

    bad = [x for x in cases if _counted(c.q_unwrap_step, *x) != py(*x)]
    assert bad[:5] == []


def test_sat_clamp_counts(c: ctypes.CDLL) -> None:
    xs = int64s(seed=17)
    lo, hi = -(2**23), 2**23 - 1

    def py(x: int) -> tuple[int, int]:
        counters = [0]
        return qm.sat_clamp(x, lo, hi, counters, 0), counters[0]

    bad = [x for x in xs if _counted(c.tasr_api_sat_clamp, x, lo, hi) != py(x)]
    assert bad[:5] == []


def test_edge_conversion_matches_the_binding(c: ctypes.CDLL) -> None:
    # lroundf on the float32 bit pattern (C) = binding.edge_q (Python), counter included
    rng = np.random.default_rng([RNG_SEED, 18])
    mags = 10.0 ** rng.uniform(-12, 12, size=2000)
    values = (mags * rng.choice([-1.0, 1.0], size=2000)).tolist()
    values += [0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, 2**31, -(2**31), 2**31 - 128, 1e-45]
    values += [math.inf, -math.inf, math.nan, 3.5e38, -3.5e38, 255.99999, -256.0, 256.0]
    values += [k / 2**23 + 0.5 / 2**23 for k in range(-50, 50)]  # ties at 23 fraction bits

    def py(v: float, f: int) -> tuple[int, int]:
        counters = [0]
        return edge_q(v, f, counters), counters[0]

    bad = [
        (v, f)
        for v in values
        for f in (0, 21, 22, 23, 26, 31)
        if _counted(c.tasr_edge_q, v, f) != py(v, f)
    ]
    assert bad[:5] == []
