"""Fixed-point arithmetic primitives of the STM32F4 firmware: the executable specification.

Each function here has exact integer semantics that a C implementation on the Cortex-M4
reproduces bit for bit (its C form is in ``docs/fixed_point.md``). Values are plain Python
``int`` holding C ``int32_t`` / ``int64_t`` quantities; every result is saturated to its C
type, never wrapped. Operands are NOT range-checked (speed: a few hundred calls a tick):
they must be int32 (int64 for accumulators), which every primitive here returns.

A Q format ``Qm.f`` is an int32 with ``f`` fraction bits and ``m = 31 - f`` integer bits,
value = raw / 2^f. Q9.22, the continuous-yaw format of :data:`ANGLE_FRAC_BITS`::

    bit:   31  30                22  21                                     0
          +---+--------------------+-----------------------------------------+
          | s |  9 integer bits    |  22 fraction bits                       |
          +---+--------------------+-----------------------------------------+
    value = raw / 2^22, range [-512, 512 - 2^-22] rad, LSB 2.38e-7 rad

A product of a Qa and a Qb number is an exact int64 in Q(a+b); ``q_mul(a, b, shift)``
returns it in Q(a+b-shift), rounded and saturated.

Rounding rule everywhere (unless said otherwise): a right shift by n rounds half up,
``(x + 2^(n-1)) >> n`` with an arithmetic shift, computed in C without int64 overflow as
``(x >> n) + ((x >> (n-1)) & 1)``. Conversions from float round half away from zero (C
``lround``); divisions round half away from zero.

Saturation accounting: a C firmware keeps ``uint32_t sat_count[N_SIGNALS]``; here it is a
``list[int]`` passed with a signal ``index`` to :func:`sat_clamp`, :func:`count_event` and
the optional ``counters``/``index`` of :func:`q_div`, :func:`q_sqrt`, :func:`unwrap_step`.
Counters are sticky and saturate at ``UINT32_MAX``.

CMSIS-DSP kernels (:func:`arm_mult_q31`, :func:`arm_add_q31`, :func:`arm_sub_q31`,
:func:`arm_sin_cos_q31`, :func:`arm_sqrt_q31`) are bit-exact ports of CMSIS-DSP 1.16.2
(the version inside the ``cmsisdsp`` 1.10.1 Python package), including its quirks.
"""

from __future__ import annotations

from math import isnan, isqrt

from firmware_py.errors import QFormatError
from firmware_py.stm32.qtables import (
    INV_PI_Q32,
    PI_Q,
    PI_Q_MAX_FRAC_BITS,
    SIN_TABLE_Q31,
    SQRT_INIT_LUT_Q28,
    TANH_N,
    TANH_STEP_BITS,
    TANH_TABLE_Q31,
)

INT32_MIN = -(2**31)
INT32_MAX = 2**31 - 1
INT64_MIN = -(2**63)
INT64_MAX = 2**63 - 1
UINT32_MAX = 2**32 - 1
UINT64_MAX = 2**64 - 1

ARM_MATH_SUCCESS = 0  # CMSIS-DSP arm_status
ARM_MATH_ARGUMENT_ERROR = -1  # CMSIS-DSP arm_status: negative sqrt argument

ANGLE_FRAC_BITS = 22  # Q9.22 continuous angles: ±512 rad, LSB 2.38e-7 [rad]
MAX_FRAC_BITS = 31  # Q0.31 is the finest int32 format
MAX_SHIFT = 63  # right shifts of an int64 value

# 2^(n-1) for a rounding right shift by n (0 for n = 0); a dict so that a bad shift count
# (negative or too large) raises KeyError instead of silently indexing from the end.
_HALF: dict[int, int] = {n: (1 << (n - 1)) if n else 0 for n in range(MAX_SHIFT + 1)}
_SSAT_MAX: dict[int, int] = {bits: (1 << (bits - 1)) - 1 for bits in range(1, 33)}
_FRAC_OK: frozenset[int] = frozenset(range(MAX_FRAC_BITS + 1))


def _format_error(name: str, value: object, allowed: str) -> QFormatError:
    return QFormatError(name, value, allowed)


def _check_frac(frac_bits: int, hi: int = MAX_FRAC_BITS, name: str = "frac_bits") -> None:
    if type(frac_bits) is not int or not 0 <= frac_bits <= hi:
        raise _format_error(name, frac_bits, f"an int in 0..{hi}")


# --------------------------------------------------------------------------------------
# Saturation, conversions, C integer semantics
# --------------------------------------------------------------------------------------


def ssat(x: int, bits: int) -> int:
    """Saturate ``x`` to a signed ``bits``-bit integer, as the M4 ``__SSAT(x, bits)``.

    ``bits`` in 1..32; the result is in [-2^(bits-1), 2^(bits-1) - 1].
    """
    try:
        hi = _SSAT_MAX[bits]
    except KeyError:
        raise _format_error("bits", bits, "an int in 1..32 (__SSAT)") from None
    if x > hi:
        return hi
    if x < -hi - 1:
        return -hi - 1
    return x


def sat32(x: int) -> int:
    """Saturate any integer to int32 (C: compare and clamp, or ``__SSAT(x, 32)`` on int64)."""
    if x > 2147483647:
        return 2147483647
    if x < -2147483648:
        return -2147483648
    return x


def sat64(x: int) -> int:
    """Saturate any integer to int64 (the exact sum/product clamped, never wrapped)."""
    if x > INT64_MAX:
        return INT64_MAX
    if x < INT64_MIN:
        return INT64_MIN
    return x


def wrap32(x: int) -> int:
    """Two's-complement wrap to int32, as the C cast ``(int32_t)(uint32_t)x``.

    Only for quantities that are periodic modulo 2^32 by design (q31 angles of
    :func:`arm_sin_cos_q31`); arithmetic results saturate instead.
    """
    return ((x + 0x80000000) & 0xFFFFFFFF) - 0x80000000


def require_int32(value: int, name: str) -> int:
    """Return ``value`` if it is an int in int32 range, else raise :class:`QFormatError`.

    For HAL edges and tests: the arithmetic primitives do not check their operands.
    """
    if type(value) is not int or not INT32_MIN <= value <= INT32_MAX:
        raise _format_error(name, value, f"an int in [{INT32_MIN}, {INT32_MAX}]")
    return value


def to_q(value: float, frac_bits: int) -> int:
    """Convert a float to Q(31-f).f: round half away from zero, saturate to int32.

    C: ``lround((double)value * (1 << f))`` clamped; it equals ``lroundf(value * 2^f)``
    for every float32 ``value`` (scaling by a power of two is exact). ±inf saturate.
    For HAL edges (MAVLink floats, parameters) and tests only, never in the control path.

    Raises :class:`QFormatError` for NaN or a ``frac_bits`` outside 0..31.
    """
    if frac_bits not in _FRAC_OK:
        _check_frac(frac_bits)  # raises with the allowed range
    scaled = float(value) * (1 << frac_bits)  # exact: multiplication by 2^f
    if isnan(scaled):
        raise _format_error("value", value, "a number, not NaN")
    if scaled >= 2147483647.0:
        return INT32_MAX
    if scaled <= -2147483648.0:
        return INT32_MIN
    r = int(scaled)  # truncation toward zero
    rest = scaled - r  # exact in binary floating point
    if rest >= 0.5:
        return r + 1
    if rest <= -0.5:
        return r - 1
    return r


def from_q(q: int, frac_bits: int) -> float:
    """Return the real value of a Q number, ``q / 2^frac_bits`` (HAL edges and tests only).

    ``frac_bits`` in 0..63 so that int64 accumulators (Q2f) can be read too; exact for
    |q| < 2^53.
    """
    if type(frac_bits) is not int or not 0 <= frac_bits <= MAX_SHIFT:
        raise _format_error("frac_bits", frac_bits, f"an int in 0..{MAX_SHIFT}")
    return q / (1 << frac_bits)


def c_div(a: int, b: int) -> int:
    """Integer division truncating toward zero, as C ``a / b`` (Python ``//`` floors).

    The mathematical truncated quotient: C's overflow case ``INT32_MIN / -1`` returns
    2^31 here, so saturate it if it can occur (:func:`q_div` does). Raises
    ``ZeroDivisionError`` for ``b == 0`` (undefined in C; use :func:`q_div`).
    """
    if b == 0:
        raise ZeroDivisionError("c_div: divisor is 0 (undefined in C); use q_div to saturate")
    q = a // b
    if q < 0 and q * b != a:
        return q + 1  # floor → toward zero for an inexact negative quotient
    return q


def c_rem(a: int, b: int) -> int:
    """Remainder with the sign of the dividend, as C ``a % b`` (``a == c_div(a,b)*b + r``)."""
    return a - c_div(a, b) * b


def rshift_round(x: int, n: int) -> int:
    """Arithmetic right shift by ``n`` with rounding half up: ``floor(x / 2^n + 1/2)``.

    Adds 2^(n-1) then shifts (``n = 0`` returns ``x``). C, without int64 overflow for any
    int64 ``x``: ``(x >> n) + ((x >> (n - 1)) & 1)``. ``n`` in 0..63. Error ≤ 1/2 LSB of
    the result; ties go toward +∞ (-2.5 → -2, 2.5 → 3).
    """
    try:
        return (x + _HALF[n]) >> n
    except KeyError:
        raise _format_error("n", n, f"an int in 0..{MAX_SHIFT}") from None


# --------------------------------------------------------------------------------------
# Multiplication, multiply-accumulate, addition
# --------------------------------------------------------------------------------------


def q_mul(a: int, b: int, shift: int) -> int:
    """Return ``sat32(round(a · b / 2^shift))``: 64-bit product, rounded shift, saturated.

    Qa × Qb → Q(a + b - shift). The int64 product (SMULL) is exact (|a·b| ≤ 2^62); C
    rounds with ``(p >> s) + ((p >> (s-1)) & 1)``, which cannot overflow. Error ≤ 1/2 LSB
    unless saturated. ``shift`` in 0..63.
    """
    try:
        p = (a * b + _HALF[shift]) >> shift
    except KeyError:
        raise _format_error("shift", shift, f"an int in 0..{MAX_SHIFT}") from None
    if p > 2147483647:
        return 2147483647
    if p < -2147483648:
        return -2147483648
    return p


def q_dot2(a: int, b: int, c: int, d: int, shift: int) -> int:
    """Return ``sat32(round((a·b + c·d) / 2^shift))``, e.g. one row of a 2-D rotation.

    The exact sum exceeds int64 only for a = b = c = d = INT32_MIN (2^63); a C version that
    saturates the int64 sum there returns the same bits for every shift (rounding 2^63 − 1
    and 2^63 agree for shift ≥ 1; both saturate for shift 0). Error ≤ 1/2 LSB unless
    saturated. ``shift`` in 0..63.
    """
    try:
        p = (a * b + c * d + _HALF[shift]) >> shift
    except KeyError:
        raise _format_error("shift", shift, f"an int in 0..{MAX_SHIFT}") from None
    if p > 2147483647:
        return 2147483647
    if p < -2147483648:
        return -2147483648
    return p


def q_mac(acc: int, a: int, b: int) -> int:
    """64-bit multiply-accumulate ``sat64(acc + a·b)`` (SMLAL with an overflow check).

    The accumulator saturates at INT64_MIN/MAX instead of wrapping as SMLAL would.
    """
    s = acc + a * b
    if s > INT64_MAX:
        return INT64_MAX
    if s < INT64_MIN:
        return INT64_MIN
    return s


def q_acc_round(acc: int, shift: int) -> int:
    """Return an int64 accumulator as int32: ``sat32(rshift_round(acc, shift))``."""
    return sat32(rshift_round(acc, shift))


def q_add(a: int, b: int) -> int:
    """Saturating int32 addition, ``__QADD(a, b)`` (= :func:`arm_add_q31`)."""
    s = a + b
    if s > 2147483647:
        return 2147483647
    if s < -2147483648:
        return -2147483648
    return s


def q_sub(a: int, b: int) -> int:
    """Saturating int32 subtraction, ``__QSUB(a, b)`` (= :func:`arm_sub_q31`)."""
    s = a - b
    if s > 2147483647:
        return 2147483647
    if s < -2147483648:
        return -2147483648
    return s


def q_neg(a: int) -> int:
    """Saturating negation, ``__QSUB(0, a)``: -INT32_MIN is INT32_MAX."""
    return 2147483647 if a == -2147483648 else -a


def q_abs(a: int) -> int:
    """Saturating absolute value, as ``arm_abs_q31``: |INT32_MIN| is INT32_MAX."""
    if a >= 0:
        return a
    return 2147483647 if a == -2147483648 else -a


def q_rescale(x: int, from_bits: int, to_bits: int) -> int:
    """Convert Q(31-from).from to Q(31-to).to: rounded right shift or saturating left shift.

    Fewer fraction bits: :func:`rshift_round` (error ≤ 1/2 new LSB). More fraction bits:
    exact ``x << (to - from)`` saturated to int32 (C: ``__SSAT`` of the int64 shift).
    """
    if from_bits not in _FRAC_OK or to_bits not in _FRAC_OK:
        _check_frac(from_bits, name="from_bits")  # raises for the bad one
        _check_frac(to_bits, name="to_bits")
    if to_bits <= from_bits:
        n = from_bits - to_bits
        return (x + _HALF[n]) >> n
    return sat32(x << (to_bits - from_bits))


# --------------------------------------------------------------------------------------
# Division and square root
# --------------------------------------------------------------------------------------


def q_div(
    num: int, den: int, frac_bits: int, counters: list[int] | None = None, index: int = 0
) -> int:
    """Saturating rounded division ``round(num · 2^frac_bits / den)``; never raises on data.

    Qa / Qb → Q(a - b + frac_bits). Rounds half away from zero (error ≤ 1/2 LSB), then
    saturates to int32. ``den == 0`` returns +INT32_MAX for num > 0, -INT32_MAX for
    num < 0, 0 for num == 0. A division by zero or a saturated quotient increments
    ``counters[index]`` when ``counters`` is given. ``frac_bits`` in 0..31.
    """
    if frac_bits not in _FRAC_OK:
        _check_frac(frac_bits)  # raises with the allowed range
    if den == 0:
        if counters is not None:
            count_event(counters, index)
        if num > 0:
            return INT32_MAX
        return -INT32_MAX if num < 0 else 0
    an = (num if num >= 0 else -num) << frac_bits
    ad = den if den >= 0 else -den
    q = (an + (ad >> 1)) // ad  # floor(|n|/|d| + 1/2): exact also for odd |d|
    if (num < 0) != (den < 0):
        q = -q
    if q > INT32_MAX or q < INT32_MIN:
        if counters is not None:
            count_event(counters, index)
        return INT32_MAX if q > 0 else INT32_MIN
    return q


def isqrt_u64(x: int) -> int:
    """Floor square root of a uint64 (exact): the unique r with r² ≤ x < (r + 1)².

    Bit-identical to :func:`isqrt_u64_digitwise`, the loop the C firmware runs (the M4 has
    no integer square root and its FPU is single precision); computed here by
    ``math.isqrt`` for speed. ``x`` in 0..2^64-1, result in 0..2^32-1.
    """
    if type(x) is not int or not 0 <= x <= UINT64_MAX:
        raise _format_error("x", x, "an int in 0..2**64-1 (uint64_t)")
    return isqrt(x)


def isqrt_u64_digitwise(x: int) -> int:
    """Floor square root of a uint64 by the binary digit-by-digit method (32 iterations).

    The C reference: ``one`` starts at the highest power of four ≤ x; each step tries to
    set one result bit. Only uint64 adds, subtracts and shifts; ``res + one`` stays below
    2^63 (at most 1.25 · 2^62, at x = 2^64 - 1).
    """
    if type(x) is not int or not 0 <= x <= UINT64_MAX:
        raise _format_error("x", x, "an int in 0..2**64-1 (uint64_t)")
    op = x
    res = 0
    one = 1 << 62
    while one > op:
        one >>= 2
    while one:
        if op >= res + one:
            op -= res + one
            res = (res >> 1) + one
        else:
            res >>= 1
        one >>= 2
    return res


def q_sqrt(x: int, frac_bits: int, counters: list[int] | None = None, index: int = 0) -> int:
    """Square root in the same Q format, rounded to nearest: ``round(sqrt(x · 2^f))``.

    Exact integer square root of the uint64 ``x << f`` (≤ 2^62), then +1 when the remainder
    exceeds the root (error ≤ 1/2 LSB; the result always fits int32). ``x < 0`` returns 0
    and increments ``counters[index]`` when ``counters`` is given. ``frac_bits`` in 0..31.

    For the root of a sum of products (Q2f int64, e.g. fhan's d² + 8r|y|) use
    :func:`isqrt_u64` directly: sqrt of a Q2f value is in Qf.
    """
    if frac_bits not in _FRAC_OK:
        _check_frac(frac_bits)  # raises with the allowed range
    if x <= 0:
        if x < 0 and counters is not None:
            count_event(counters, index)
        return 0
    n = x << frac_bits
    r = isqrt(n)
    if n - r * r > r:  # n ≥ r² + r + 1 > (r + 1/2)²
        r += 1
    return r


# --------------------------------------------------------------------------------------
# CMSIS-DSP kernels, bit-exact (CMSIS-DSP 1.16.2)
# --------------------------------------------------------------------------------------


def arm_mult_q31(a: int, b: int) -> int:
    """CMSIS-DSP ``arm_mult_q31`` on one sample: ``__SSAT((a·b) >> 32, 31) << 1``.

    Truncates (floor) to 2^-30 and its LSB is always 0; INT32_MIN² gives 0x7FFFFFFE.
    """
    p = (a * b) >> 32
    if p > 0x3FFFFFFF:
        p = 0x3FFFFFFF
    elif p < -0x40000000:
        p = -0x40000000
    return p << 1


arm_add_q31 = q_add
arm_sub_q31 = q_sub

_SQRT_LUT = SQRT_INIT_LUT_Q28


def arm_sqrt_q31(x: int) -> tuple[int, int]:
    """CMSIS-DSP ``arm_sqrt_q31``: return ``(status, sqrt(x))`` for a q31 ``x``.

    Normalizes x by an even shift into [0.25, 1), takes a 1/sqrt first guess from the
    32-entry LUT, runs three Newton steps ``v = v (3 - x v²) / 2`` in Q3.28 with truncating
    shifts, multiplies by x and shifts back (truncating). ``x == 0`` → ``(0, 0)``; ``x < 0``
    → ``(ARM_MATH_ARGUMENT_ERROR, 0)``. Bit-exact to CMSIS-DSP for every int32 input
    (checked exhaustively); error vs the exact root in [-10, +8] LSB (see docs).
    Every intermediate fits int32, so no C truncation has to be mirrored.
    """
    if x <= 0:
        return (ARM_MATH_SUCCESS, 0) if x == 0 else (ARM_MATH_ARGUMENT_ERROR, 0)
    sign_bits = 31 - x.bit_length()  # __CLZ(x) - 1
    sh = sign_bits - (sign_bits & 1)  # even normalization shift
    n = x << sh
    v = _SQRT_LUT[(n >> 26) - 8]
    v = (v * (0x30000000 - ((n * ((v * v) >> 28)) >> 31))) >> 29
    v = (v * (0x30000000 - ((n * ((v * v) >> 28)) >> 31))) >> 29
    v = (v * (0x30000000 - ((n * ((v * v) >> 28)) >> 31))) >> 29
    return ARM_MATH_SUCCESS, ((n * v) >> 28) >> (sh >> 1)


_SINCOS_DN = 0x1921FB5  # 2π / 512 in Q31 (CMSIS-DSP "Dn")


def _neg_wrap32(v: int) -> int:
    # C negation of an int32: -INT32_MIN wraps to INT32_MIN (CMSIS's cos branch at -90°).
    return v if v == INT32_MIN else -v


def _cubic_coeffs(f1: int, f2: int, d1: int, d2: int) -> tuple[int, int, int, int]:
    """Per-interval constants of CMSIS-DSP's cubic Hermite interpolation in sin_cos_q31."""
    dn = _SINCOS_DN
    df = f2 - f1
    a31 = (dn * (d1 + d2) - (df << 32)) >> 31  # first "temp >> 31", input-independent
    b = ((3 * df) << 31) - (d2 + (d1 << 1)) * dn
    c = d1 * dn
    return a31, b, c, f1


def _make_sincos_coeffs() -> tuple[tuple[int, ...], ...]:
    t = SIN_TABLE_Q31
    rows = []
    for i_s in range(512):
        i_c = (i_s + 128) & 0x1FF
        sin_c = _cubic_coeffs(t[i_s], t[i_s + 1], t[i_c], t[i_c + 1])
        cos_c = _cubic_coeffs(t[i_c], t[i_c + 1], _neg_wrap32(t[i_s]), _neg_wrap32(t[i_s + 1]))
        rows.append(sin_c + cos_c)
    return tuple(rows)


# Constant sub-expressions of arm_sin_cos_q31 per table interval (same integer operations
# as the C code, hoisted out of the call): (A>>31, B, C, f1) for sin, then for cos.
_SINCOS_COEFFS = _make_sincos_coeffs()


def _sin_cos_u32(u: int) -> tuple[int, int]:
    """arm_sin_cos_q31 on the angle's uint32 bit pattern ``u`` (any int: taken mod 2^32)."""
    a, b, c, f1, a2, b2, c2, f2 = _SINCOS_COEFFS[(u >> 23) & 0x1FF]
    fr = (u & 0x7FFFFF) << 8  # C: (theta - (indexS << 23)) << 8, in [0, 2^31)
    s = (fr * ((fr * ((fr * a + b) >> 31) + c) >> 31) >> 31) + f1
    k = (fr * ((fr * ((fr * a2 + b2) >> 31) + c2) >> 31) >> 31) + f2
    if s > 2147483647:
        s = 2147483647
    elif s < -2147483648:
        s = -2147483648
    if k > 2147483647:
        k = 2147483647
    elif k < -2147483648:
        k = -2147483648
    return s, k


def _sin_cos_sym(u: int, negate_sin: bool) -> tuple[int, int]:
    """The kernel at a non-negative angle 0 ≤ u ≤ 2^31, sin negated for a negative angle."""
    a, b, c, f1, a2, b2, c2, f2 = _SINCOS_COEFFS[u >> 23]
    fr = (u & 0x7FFFFF) << 8
    s = (fr * ((fr * ((fr * a + b) >> 31) + c) >> 31) >> 31) + f1
    k = (fr * ((fr * ((fr * a2 + b2) >> 31) + c2) >> 31) >> 31) + f2
    # sin ≥ -5 LSB on [0°, 180°]: only its upper clip can act. (A compare beats min().)
    if s > 2147483647:  # noqa: PLR1730
        s = 2147483647
    if k > 2147483647:
        k = 2147483647
    elif k < -2147483648:
        k = -2147483648
    return (-s if negate_sin else s), k


def arm_sin_cos_q31(theta: int) -> tuple[int, int]:
    """CMSIS-DSP ``arm_sin_cos_q31``: return ``(sin, cos)`` in q31 of a q31 angle.

    ``theta`` in [-1, 1) maps to [-180°, 180°) (value · π rad). 512-entry sine table,
    cubic Hermite interpolation between nodes with the table's neighbours as slopes,
    Horner evaluation in int64 with truncating shifts, result saturated. Bit-exact to
    CMSIS-DSP, including its defect at -90°: the cos slope -sin(-90°) = +1 is negated in
    int32 and wraps to INT32_MIN, so for theta within ±2^-8 of -0.5 (-90° ± 0.7°) cos is
    wrong by up to 7.8e6 LSB (3.6e-3). Elsewhere |error| ≤ 4.4 LSB. The firmware uses
    :func:`sin_cos_q31`, which avoids the defect.
    """
    return _sin_cos_u32(theta)


def sin_cos_q31(theta: int) -> tuple[int, int]:
    """``(sin, cos)`` of a q31 angle (units of π) without CMSIS-DSP's -90° defect.

    Evaluates :func:`arm_sin_cos_q31` at |theta| (cos is even, sin odd): for a
    non-negative angle the kernel never negates INT32_MIN. C:
    ``arm_sin_cos_q31(t < 0 ? (int32_t)(0u - (uint32_t)t) : t, &s, &c); if (t < 0) s = -s;``
    (|INT32_MIN| wraps to INT32_MIN = -180°, which is fine). |error| ≤ 4.4 LSB.
    """
    if theta < 0:
        return _sin_cos_sym(-theta, True)
    return _sin_cos_sym(theta, False)


def sin_cos_rad_q(theta_q: int, frac_bits: int) -> tuple[int, int]:
    """Return ``(sin θ, cos θ)`` in q31 for an angle θ in radians in Q(31-f).f.

    θ/π in q31 is computed in integers, ``t = rshift_round(θ · INV_PI_Q32, f + 1)`` with
    ``INV_PI_Q32 = round(2^32/π)``, wrapped mod 2^32 (the angle is periodic: no range
    limit), then :func:`sin_cos_q31`. Angle error ≤ 0.5 + 0.077·|θ[rad]| q31 LSB (π/2^31
    rad each), so |error| ≤ 4.4 + π(0.5 + 0.077|θ|) LSB. Half angles: passing θ with
    ``frac_bits + 1`` reads it as θ/2, so ``sin_cos_rad_q(theta_e, f + 1)`` gives
    sin(θe/2), cos(θe/2). ``frac_bits`` in 0..31.
    """
    try:
        half = _HALF_F1[frac_bits]
    except KeyError:
        raise _format_error("frac_bits", frac_bits, f"an int in 0..{MAX_FRAC_BITS}") from None
    # Biased wrapped angle: t - 2^31 is θ/π in q31, in [-2^31, 2^31).
    t = (((theta_q * INV_PI_Q32 + half) >> (frac_bits + 1)) + 0x80000000) & 0xFFFFFFFF
    neg = t < 0x80000000
    u = 0x80000000 - t if neg else t - 0x80000000  # |angle|, 0 ≤ u ≤ 2^31
    # Body of _sin_cos_sym, inlined: this is the hot entry point of the control law.
    a, b, c, f1, a2, b2, c2, f2 = _SINCOS_COEFFS[u >> 23]
    fr = (u & 0x7FFFFF) << 8
    s = (fr * ((fr * ((fr * a + b) >> 31) + c) >> 31) >> 31) + f1
    k = (fr * ((fr * ((fr * a2 + b2) >> 31) + c2) >> 31) >> 31) + f2
    if s > 2147483647:  # noqa: PLR1730  (sin ≥ -5 LSB here)
        s = 2147483647
    if k > 2147483647:
        k = 2147483647
    elif k < -2147483648:
        k = -2147483648
    return (-s if neg else s), k


# 2^f: the rounding half of the shift by f + 1 in sin_cos_rad_q, keyed by f.
_HALF_F1: dict[int, int] = {f: 1 << f for f in range(MAX_FRAC_BITS + 1)}


# --------------------------------------------------------------------------------------
# tanh
# --------------------------------------------------------------------------------------

_TANH = TANH_TABLE_Q31
# Fraction bits of the position inside a table segment, per input format (may be < 0).
_TANH_SHIFT: dict[int, int] = {f: f - TANH_STEP_BITS for f in range(MAX_FRAC_BITS + 1)}
TANH_MAX_ERROR_LSB = 3155  # [q31 LSB] h²/8·max|tanh″|·2³¹ = 3153.1, + 1/2 table, + 1/2 interp.


def tanh_q(x_q: int, frac_bits: int) -> int:
    """tanh of a Q(31-f).f number, in q31 (Q0.31), by table and linear interpolation.

    Table of tanh(i/256), i = 0..3072 (x in [0, 12]), rounded to q31; |x| ≥ 12 returns
    ±INT32_MAX (the table already reaches INT32_MAX at x ≈ 10.9). Odd symmetry is exact:
    tanh_q(-x) = -tanh_q(x). Interpolation ``y0 + rshift_round((y1 - y0)·frac, s)`` with
    ``s = f - 8`` fraction bits of the segment. Max error 3154 LSB (1.47e-6), from the
    interpolation, h²/8 · max|tanh''|. ``frac_bits`` in 0..31.
    """
    try:
        s = _TANH_SHIFT[frac_bits]
    except KeyError:
        raise _format_error("frac_bits", frac_bits, f"an int in 0..{MAX_FRAC_BITS}") from None
    ax = -x_q if x_q < 0 else x_q
    if s >= 0:
        i = ax >> s
        if i >= TANH_N:
            y = 2147483647
        else:
            y0 = _TANH[i]
            y = y0 + (((_TANH[i + 1] - y0) * (ax & ((1 << s) - 1)) + _HALF[s]) >> s)
    else:
        i = ax << -s
        y = 2147483647 if i >= TANH_N else _TANH[i]
    return -y if x_q < 0 else y


# --------------------------------------------------------------------------------------
# Angles
# --------------------------------------------------------------------------------------

_TWO_PI_Q: dict[int, int] = {f: 2 * p for f, p in enumerate(PI_Q)}  # 2·round(π 2^f)


def pi_q(frac_bits: int) -> int:
    """π as a Q(31-f).f integer, ``round(π · 2^f)``; ``frac_bits`` in 0..29."""
    _check_frac(frac_bits, PI_Q_MAX_FRAC_BITS)
    return PI_Q[frac_bits]


def wrap_pi_q(theta_q: int, frac_bits: int) -> int:
    """Wrap an angle in Q(31-f).f radians to (-PI, PI], PI = ``pi_q(f)``, exactly.

    Subtracts the multiple of 2·PI that lands in (-PI, PI] (one integer remainder and at
    most one correction; C in docs). Because PI is π rounded to the format, the period is
    2·PI, not 2π: an angle k turns away from the interval is off by at most k LSB from the
    true mod-2π value, and the interval edge differs from π by ≤ 1/2 LSB. Wrap differences
    of nearby angles (θ_ref - θ), not raw angles of many turns. ``frac_bits`` in 0..29.
    """
    try:
        two_pi = _TWO_PI_Q[frac_bits]
    except KeyError:
        raise _format_error("frac_bits", frac_bits, f"an int in 0..{PI_Q_MAX_FRAC_BITS}") from None
    r = theta_q % two_pi  # [0, 2·PI); the residue is unique, so equal to C's % + fix-up
    if r > two_pi >> 1:
        r -= two_pi
    return r


UNWRAP_MAX_FRAC_BITS = 28  # 2·PI must fit int32 for the C difference new_raw - prev_raw
_TWO_PI_UNWRAP: dict[int, int] = {f: _TWO_PI_Q[f] for f in range(UNWRAP_MAX_FRAC_BITS + 1)}


def unwrap_step(
    prev_raw: int,
    prev_cont: int,
    new_raw: int,
    frac_bits: int = ANGLE_FRAC_BITS,
    *,
    counters: list[int] | None = None,
    index: int = 0,
) -> int:
    """One step of yaw unwrapping: ``cont = prev_cont + wrap_pi_q(new_raw - prev_raw)``.

    Raw IMU readings in (-π, π], the continuous angle and the result all in Q(31-f).f.
    Assumes |true change| < π per step (at 50 Hz: |r| < 157 rad/s). The sum saturates at
    the int32 limits (±512 rad at Q9.22) and then increments ``counters[index]`` when
    ``counters`` is given. ``frac_bits`` in 0..28.
    """
    try:
        two_pi = _TWO_PI_UNWRAP[frac_bits]
    except KeyError:
        raise _format_error(
            "frac_bits", frac_bits, f"an int in 0..{UNWRAP_MAX_FRAC_BITS}"
        ) from None
    d = (new_raw - prev_raw) % two_pi
    if d > two_pi >> 1:
        d -= two_pi
    c = prev_cont + d
    if c > INT32_MAX or c < INT32_MIN:
        if counters is not None:
            count_event(counters, index)
        return INT32_MAX if c > 0 else INT32_MIN
    return c


# --------------------------------------------------------------------------------------
# Saturation accounting
# --------------------------------------------------------------------------------------


def new_sat_counters(n_signals: int) -> list[int]:
    """Return ``n_signals`` zeroed saturation counters (C: ``uint32_t sat_count[N]``)."""
    if type(n_signals) is not int or n_signals < 1:
        raise _format_error("n_signals", n_signals, "an int ≥ 1")
    return [0] * n_signals


def count_event(counters: list[int], index: int) -> None:
    """Increment ``counters[index]``, sticking at UINT32_MAX (never wraps to 0).

    C: ``if (sat_count[i] != UINT32_MAX) sat_count[i]++;``. An index outside the array
    raises :class:`QFormatError` (negative indices are not Python-wrapped).
    """
    if type(index) is not int or not 0 <= index < len(counters):
        raise _format_error("index", index, f"an int in 0..{len(counters) - 1}")
    c = counters[index]
    if c < UINT32_MAX:
        counters[index] = c + 1


def sat_round32(acc: int, shift: int, counters: list[int], index: int) -> int:
    """An int64 accumulator to int32: ``sat_clamp(rshift_round(acc, shift), INT32_MIN,
    INT32_MAX, counters, index)`` in one call (C: the rounded shift, ``__SSAT`` and the
    count). ``shift`` in 0..63; the same results, counts and errors as the two calls."""
    try:
        x = (acc + _HALF[shift]) >> shift
    except KeyError:
        raise _format_error("n", shift, f"an int in 0..{MAX_SHIFT}") from None
    if x > 2147483647:
        count_event(counters, index)
        return 2147483647
    if x < -2147483648:
        count_event(counters, index)
        return -2147483648
    return x


def sat_clamp(x: int, lo: int, hi: int, counters: list[int], index: int) -> int:
    """Clamp ``x`` to [lo, hi]; when it clamps, increment ``counters[index]`` (sticky).

    C: ``if (x > hi) { x = hi; count(i); } else if (x < lo) { x = lo; count(i); }``.
    ``lo > hi`` raises :class:`QFormatError` (checked on the clamping path, which every
    x takes when lo > hi, so the fast path costs nothing).
    """
    if x > hi:
        if lo > hi:
            raise _format_error("lo", lo, f"lo ≤ hi = {hi}")
        count_event(counters, index)
        return hi
    if x < lo:
        if lo > hi:
            raise _format_error("lo", lo, f"lo ≤ hi = {hi}")
        count_event(counters, index)
        return lo
    return x
