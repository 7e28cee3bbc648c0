"""Constant lookup tables of the fixed-point primitives, generated at import in integers.

Every entry is computed with exact big-integer arithmetic (π by Machin's formula, sin and
exp by Taylor series carried at ``_GUARD_BITS`` fraction bits), then rounded half away from
zero to the table's format. No float and no libm is involved, so the tables are the same
on every platform, and a C build can embed them as ``static const int32_t`` arrays
(``python -m firmware_py.stm32.qtables`` prints them as C).

Tables
------
``SIN_TABLE_Q31``
    513 entries, ``round(sin(2π i / 512) · 2³¹)`` saturated to int32: CMSIS-DSP's
    ``sinTable_q31`` (entry 128 is ``INT32_MAX``, entry 384 is ``INT32_MIN``).
``SQRT_INIT_LUT_Q28``
    32 entries, ``round(2²⁸ / sqrt((i + 8) / 32))``: CMSIS-DSP's ``sqrt_initial_lut_q31``
    (first guess of 1/sqrt(x) in Q3.28 for a mantissa x in [0.25, 1)).
``TANH_TABLE_Q31``
    ``TANH_N + 1`` entries, ``round(tanh(i / 2^TANH_STEP_BITS) · 2³¹)`` saturated to int32,
    for x in [0, TANH_X_MAX]; entries are ``INT32_MAX`` from x ≈ 10.9 on (tanh · 2³¹ within
    1.5 of 2³¹), so saturation beyond the table is seamless.
``PI_Q``
    ``PI_Q[f] = round(π · 2^f)`` for f = 0..29 (the largest that fits int32).
``INV_PI_Q32``
    ``round(2³² / π)`` = 1367130551: 1/π in Q0.32, which fits a signed int32.
"""

from __future__ import annotations

from math import isqrt

_GUARD_BITS = 160  # fraction bits of the big-integer intermediates (≫ 32 + rounding margin)
_ONE = 1 << _GUARD_BITS

SIN_TABLE_SIZE = 512  # [entries per 2π] CMSIS-DSP FAST_MATH_TABLE_SIZE
TANH_STEP_BITS = 8  # table step h = 2^-8 [1] in the argument of tanh
TANH_X_MAX = 12  # [1] last table abscissa; tanh(12) · 2³¹ rounds to 2³¹ (saturated)
TANH_N = TANH_X_MAX << TANH_STEP_BITS  # number of table intervals (3072)
PI_Q_MAX_FRAC_BITS = 29  # π · 2^29 < 2³¹ ≤ π · 2^30

_INT32_MAX = 2**31 - 1
_INT32_MIN = -(2**31)


def _round_fixed(v: int, from_bits: int, to_bits: int) -> int:
    """Round a big fixed-point value from ``from_bits`` to ``to_bits`` fraction bits.

    Rounds half away from zero, as C ``lround``.
    """
    shift = from_bits - to_bits
    half = 1 << (shift - 1)
    if v >= 0:
        return (v + half) >> shift
    return -((-v + half) >> shift)


def _atan_inv(x: int, one: int) -> int:
    """atan(1/x) · one for an integer x ≥ 2, by its alternating Taylor series."""
    x2 = x * x
    term = one // x
    total = term
    k = 1
    while term:
        term //= x2
        sign_term = term // (2 * k + 1)
        total += -sign_term if k % 2 else sign_term
        k += 1
    return total


def _pi_fixed(one: int) -> int:
    """π · one by Machin's formula π/4 = 4 atan(1/5) − atan(1/239)."""
    return 4 * (4 * _atan_inv(5, one) - _atan_inv(239, one))


def _sin_fixed(x: int, one: int) -> int:
    """sin(x / one) · one for 0 ≤ x ≤ π/2 · one, by Taylor series."""
    x2 = x * x // one
    term = x
    total = x
    k = 1
    while term:
        term = -term * x2 // one // ((2 * k) * (2 * k + 1))
        total += term
        k += 1
    return total


def _exp_fixed(x: int, one: int) -> int:
    """exp(x / one) · one for 0 ≤ x ≤ one, by Taylor series."""
    term = one
    total = one
    k = 1
    while term:
        term = term * x // one // k
        total += term
        k += 1
    return total


def _sat32(v: int) -> int:
    return _INT32_MAX if v > _INT32_MAX else (_INT32_MIN if v < _INT32_MIN else v)


def _make_sin_table() -> tuple[int, ...]:
    pi = _pi_fixed(_ONE)
    quarter = SIN_TABLE_SIZE // 4
    # First quadrant only, then the exact symmetries of sin: no sign asymmetry can creep in.
    first = [
        _round_fixed(_sin_fixed(pi * i // (SIN_TABLE_SIZE // 2), _ONE), _GUARD_BITS, 31)
        for i in range(quarter + 1)
    ]
    table: list[int] = []
    for i in range(SIN_TABLE_SIZE + 1):
        q, r = divmod(i, quarter)
        if q == 4:  # i == 512: sin(2π)
            v = 0
        elif q == 0:
            v = first[r]
        elif q == 1:
            v = first[quarter - r]
        elif q == 2:
            v = -first[r]
        else:
            v = -first[quarter - r]
        table.append(_sat32(v))
    return tuple(table)


def _make_sqrt_lut() -> tuple[int, ...]:
    # round(sqrt(N)) with N = 2^61 / (i + 8) exactly: r0 = floor(sqrt(N)), then add 1 when
    # N ≥ (r0 + 1/2)², i.e. 4 · 2^61 ≥ (i + 8)(2 r0 + 1)².
    lut = []
    for i in range(32):
        den = i + 8
        r0 = isqrt((1 << 61) // den)
        lut.append(r0 + 1 if den * (2 * r0 + 1) ** 2 <= 4 * (1 << 61) else r0)
    return tuple(lut)


def _make_tanh_table() -> tuple[int, ...]:
    # tanh(x) = (e^{2x} − 1) / (e^{2x} + 1); e^{2 x_i} = e^{i/128} built by repeated
    # multiplication by e^{1/128} (relative error ≤ i · 2^-160, far below rounding).
    step = _exp_fixed(_ONE >> (TANH_STEP_BITS - 1), _ONE)  # e^{2h}, h = 2^-8
    e2x = _ONE
    table = []
    for _ in range(TANH_N + 1):
        num = (e2x - _ONE) << 32
        den = e2x + _ONE
        # floor(tanh · 2^31 + 1/2) = floor((num + den) / (2 den)); tanh ≥ 0 here.
        table.append(min((num + den) // (2 * den), _INT32_MAX))
        e2x = e2x * step >> _GUARD_BITS
    return tuple(table)


_PI_FIXED = _pi_fixed(_ONE)

SIN_TABLE_Q31: tuple[int, ...] = _make_sin_table()
SQRT_INIT_LUT_Q28: tuple[int, ...] = _make_sqrt_lut()
TANH_TABLE_Q31: tuple[int, ...] = _make_tanh_table()
PI_Q: tuple[int, ...] = tuple(
    _round_fixed(_PI_FIXED, _GUARD_BITS, f) for f in range(PI_Q_MAX_FRAC_BITS + 1)
)
INV_PI_Q32: int = _round_fixed((1 << (32 + 2 * _GUARD_BITS)) // _PI_FIXED, _GUARD_BITS, 0)


def c_arrays() -> str:
    """Return the tables as C ``static const`` array definitions (for the C firmware)."""

    def array(ctype: str, name: str, values: tuple[int, ...]) -> str:
        body = ",\n".join(
            "    " + ", ".join(f"{v}" for v in values[i : i + 8]) for i in range(0, len(values), 8)
        )
        return f"static const {ctype} {name}[{len(values)}] = {{\n{body}\n}};\n"

    return "\n".join(
        [
            array("int32_t", "sin_table_q31", SIN_TABLE_Q31),
            array("int32_t", "sqrt_init_lut_q28", SQRT_INIT_LUT_Q28),
            array("int32_t", "tanh_table_q31", TANH_TABLE_Q31),
            array("int32_t", "pi_q", PI_Q),
            f"#define INV_PI_Q32 {INV_PI_Q32}  /* round(2^32 / pi) */\n",
        ]
    )


if __name__ == "__main__":
    print(c_arrays(), end="")
