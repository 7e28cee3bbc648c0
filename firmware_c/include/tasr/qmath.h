/* Fixed-point arithmetic primitives of the STM32F4 firmware.
 *
 * The C twin of firmware_py/stm32/qmath.py, bit for bit (docs/fixed_point.md states each
 * primitive's integer semantics). Values are int32_t in a Q format, int64_t for exact
 * products and accumulators. Every result is saturated to its type, never wrapped, except
 * q_wrap32 (periodic quantities by design).
 *
 * Implementation-defined behaviour this code relies on (GCC and armclang document both):
 * >> of a negative value is an arithmetic shift, and converting an out-of-range integer
 * to a signed type wraps modulo 2^N. Left shifts of signed values are written as
 * multiplications by 2^n (no undefined behaviour for negative operands).
 *
 * Rounding: a right shift by n rounds half up, floor(x / 2^n + 1/2), computed without
 * int64 overflow as (x >> n) + ((x >> (n - 1)) & 1). Shift and format arguments are
 * constants of the law: out-of-range values are a programming error, not checked here.
 *
 * Saturation accounting: the law keeps uint32_t sat[TASR_N_SAT]; q_count increments one
 * counter, sticking at UINT32_MAX.
 */
#ifndef TASR_QMATH_H
#define TASR_QMATH_H

#include <stdint.h>

#define TASR_PI_Q_MAX_FRAC 29            /* pi * 2^29 is the largest pi that fits int32 */

/* --- saturation and C integer semantics ----------------------------------------------- */

/* Clamp an int64 to int32 (C: compare and clamp). */
static inline int32_t q_sat32(int64_t x)
{
    return x > INT32_MAX ? INT32_MAX : x < INT32_MIN ? INT32_MIN : (int32_t)x;
}

/* Saturate to a signed bits-bit integer, 1 <= bits <= 32 (the M4's __SSAT). */
static inline int32_t q_ssat(int64_t x, int bits)
{
    int64_t hi = ((int64_t)1 << (bits - 1)) - 1;
    return (int32_t)(x > hi ? hi : x < -hi - 1 ? -hi - 1 : x);
}

/* Two's-complement wrap to int32: only for quantities periodic modulo 2^32. */
static inline int32_t q_wrap32(int64_t x)
{
    return (int32_t)(uint32_t)x;
}

/* x * 2^n for an int64 that does not overflow (a left shift without UB for x < 0). */
static inline int64_t q_lsl(int64_t x, int n)
{
    return x * ((int64_t)1 << n);
}

/* Arithmetic right shift by n in 0..63, rounding half up (ties toward +inf). */
static inline int64_t q_rshift_round(int64_t x, int n)
{
    return n == 0 ? x : (x >> n) + ((x >> (n - 1)) & 1);
}

/* Increment a sticky counter (never wraps to 0). */
static inline void q_count(uint32_t *counter)
{
    if (*counter != UINT32_MAX) {
        ++*counter;
    }
}

/* Clamp x to [lo, hi]; when it clamps, count it (qmath.sat_clamp). lo <= hi. */
static inline int32_t q_sat_clamp(int64_t x, int32_t lo, int32_t hi, uint32_t *counter)
{
    if (x > hi) {
        q_count(counter);
        return hi;
    }
    if (x < lo) {
        q_count(counter);
        return lo;
    }
    return (int32_t)x;
}

/* int64 accumulator -> int32: rounded shift, counted clamp to the int32 range. */
static inline int32_t q_sat_round(int64_t acc, int shift, uint32_t *counter)
{
    return q_sat_clamp(q_rshift_round(acc, shift), INT32_MIN, INT32_MAX, counter);
}

/* --- multiplication, multiply-accumulate, addition -------------------------------------- */

/* sat32(round(a b / 2^s)), 0 <= s <= 63: Qa x Qb -> Q(a + b - s). SMULL, rounded shift. */
static inline int32_t q_mul(int32_t a, int32_t b, int s)
{
    return q_sat32(q_rshift_round((int64_t)a * b, s));
}

/* sat32(round((a b + c d) / 2^s)); the int64 sum saturates (only four INT32_MIN reach
 * 2^63), which gives the same bits as the exact sum for every s. */
static inline int32_t q_dot2(int32_t a, int32_t b, int32_t c, int32_t d, int s)
{
    int64_t acc;
    if (__builtin_add_overflow((int64_t)a * b, (int64_t)c * d, &acc)) {
        acc = INT64_MAX;
    }
    return q_sat32(q_rshift_round(acc, s));
}

/* sat64(acc + a b): SMLAL with an overflow check (both terms had acc's sign). */
static inline int64_t q_mac(int64_t acc, int32_t a, int32_t b)
{
    int64_t r;
    if (__builtin_add_overflow(acc, (int64_t)a * b, &r)) {
        r = acc < 0 ? INT64_MIN : INT64_MAX;
    }
    return r;
}

/* sat64(acc + p) for an exact int64 product p (an operand may be 2^31, e.g. |INT32_MIN|). */
static inline int64_t q_acc_add(int64_t acc, int64_t p)
{
    int64_t r;
    if (__builtin_add_overflow(acc, p, &r)) {
        r = acc < 0 ? INT64_MIN : INT64_MAX;
    }
    return r;
}

/* sat32(rshift_round(acc, s)) */
static inline int32_t q_acc_round(int64_t acc, int s)
{
    return q_sat32(q_rshift_round(acc, s));
}

/* __QADD, __QSUB: saturating int32 addition and subtraction (= arm_add_q31, arm_sub_q31). */
static inline int32_t q_add(int32_t a, int32_t b)
{
    return q_sat32((int64_t)a + b);
}

static inline int32_t q_sub(int32_t a, int32_t b)
{
    return q_sat32((int64_t)a - b);
}

/* __QSUB(0, a): -INT32_MIN is INT32_MAX. */
static inline int32_t q_neg(int32_t a)
{
    return a == INT32_MIN ? INT32_MAX : -a;
}

/* arm_abs_q31: |INT32_MIN| is INT32_MAX. */
static inline int32_t q_abs(int32_t a)
{
    return a >= 0 ? a : a == INT32_MIN ? INT32_MAX : -a;
}

/* Q(31-from).from -> Q(31-to).to: rounded right shift or saturating left shift. */
static inline int32_t q_rescale(int32_t x, int from_bits, int to_bits)
{
    if (to_bits <= from_bits) {
        return (int32_t)q_rshift_round(x, from_bits - to_bits);
    }
    return q_sat32(q_lsl(x, to_bits - from_bits));
}

/* --- division and square root (qmath.c) -------------------------------------------------- */

/* round(num 2^f / den) half away from zero, saturated to int32; den == 0 -> +-INT32_MAX
 * (0 for num == 0). A division by zero or a saturated quotient counts at *counter (may be
 * NULL). The 64-bit form needs |num| 2^f < 2^64. */
int32_t q_div(int32_t num, int32_t den, int f, uint32_t *counter);
int32_t q_div64(int64_t num, int64_t den, int f, uint32_t *counter);

/* floor(sqrt(x)), digit by digit (32 iterations of add, subtract, shift). */
uint32_t q_isqrt_u64(uint64_t x);

/* round(sqrt(x 2^f)) in the same Qf format; x < 0 returns 0 and counts (may be NULL). */
int32_t q_sqrt(int32_t x, int f, uint32_t *counter);

/* --- trigonometry, tanh, angles (qmath.c) ------------------------------------------------- */

/* (sin, cos) in q31 of a q31 angle in units of pi, without CMSIS's -90 degree defect. */
void q_sin_cos_q31(int32_t theta, int32_t *sin_out, int32_t *cos_out);

/* (sin, cos) in q31 of an angle in radians in Q(31-f).f, any value (periodic). Passing
 * theta_e with f + 1 fraction bits gives sin and cos of theta_e / 2. */
void q_sin_cos_rad(int32_t theta_q, int f, int32_t *sin_out, int32_t *cos_out);

/* tanh of a Q(31-f).f number, in q31: table of tanh(i/256), linear interpolation. */
int32_t q_tanh(int32_t x_q, int f);

/* pi as Q(31-f).f, round(pi 2^f), 0 <= f <= 29. */
int32_t q_pi(int f);

/* Wrap an angle in Q(31-f).f radians (any int64 value) to (-PI, PI], PI = q_pi(f). */
int32_t q_wrap_pi(int64_t theta_q, int f);

/* cont = prev_cont + wrap(new_raw - prev_raw), saturated to int32 and counted; f <= 28. */
int32_t q_unwrap_step(int32_t prev_raw, int32_t prev_cont, int32_t new_raw, int f,
                      uint32_t *counter);

/* --- CMSIS-DSP kernels ---------------------------------------------------------------------
 * Bit-exact ports of CMSIS-DSP 1.16.2 (cmsis_dsp.c), built unless TASR_USE_CMSIS_DSP is
 * defined; then the vendor library supplies them (the same version: arm_sqrt_q31 changed
 * in V1.9.0). */
#ifdef TASR_USE_CMSIS_DSP
#include "arm_math.h"
#else
typedef int32_t q31_t;
typedef enum {
    ARM_MATH_SUCCESS = 0,
    ARM_MATH_ARGUMENT_ERROR = -1 /* negative sqrt argument */
} arm_status;
arm_status arm_sqrt_q31(q31_t in, q31_t *out);
void arm_sin_cos_q31(q31_t theta, q31_t *sin_out, q31_t *cos_out);
void arm_mult_q31(const q31_t *a, const q31_t *b, q31_t *dst, uint32_t block_size);
void arm_add_q31(const q31_t *a, const q31_t *b, q31_t *dst, uint32_t block_size);
void arm_sub_q31(const q31_t *a, const q31_t *b, q31_t *dst, uint32_t block_size);
#endif

#endif /* TASR_QMATH_H */
