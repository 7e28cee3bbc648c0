/* The table-driven and iterative primitives of qmath.h (docs/fixed_point.md gives the
 * integer semantics of each; firmware_py/stm32/qmath.py is the specification). */
#include "tasr/qmath.h"

#include "qtables_gen.h"

/* --- division and square root --------------------------------------------------------- */

int32_t q_div64(int64_t num, int64_t den, int f, uint32_t *counter)
{
    if (den == 0) {
        if (counter != 0) {
            q_count(counter);
        }
        return num > 0 ? INT32_MAX : num < 0 ? -INT32_MAX : 0;
    }
    uint64_t an = (num < 0 ? 0u - (uint64_t)num : (uint64_t)num) << f;
    uint64_t ad = den < 0 ? 0u - (uint64_t)den : (uint64_t)den;
    uint64_t q = (an + (ad >> 1)) / ad; /* floor(|n|/|d| + 1/2), odd |d| too */
    if ((num < 0) != (den < 0)) {
        if (q > (uint64_t)1 << 31) {
            if (counter != 0) {
                q_count(counter);
            }
            return INT32_MIN;
        }
        return (int32_t)(0 - (int64_t)q);
    }
    if (q > INT32_MAX) {
        if (counter != 0) {
            q_count(counter);
        }
        return INT32_MAX;
    }
    return (int32_t)q;
}

int32_t q_div(int32_t num, int32_t den, int f, uint32_t *counter)
{
    return q_div64(num, den, f, counter); /* |num| 2^f <= 2^62 for f <= 31 */
}

uint32_t q_isqrt_u64(uint64_t x)
{
    uint64_t op = x;
    uint64_t res = 0;
    uint64_t one = (uint64_t)1 << 62;
    while (one > op) {
        one >>= 2;
    }
    while (one != 0) {
        if (op >= res + one) {
            op -= res + one;
            res = (res >> 1) + one;
        } else {
            res >>= 1;
        }
        one >>= 2;
    }
    return (uint32_t)res;
}

int32_t q_sqrt(int32_t x, int f, uint32_t *counter)
{
    if (x <= 0) {
        if (x < 0 && counter != 0) {
            q_count(counter);
        }
        return 0;
    }
    uint64_t n = (uint64_t)x << f; /* <= 2^62 */
    uint32_t r = q_isqrt_u64(n);
    if (n - (uint64_t)r * r > r) { /* n >= r^2 + r + 1 > (r + 1/2)^2 */
        r++;
    }
    return (int32_t)r;
}

/* --- trigonometry ------------------------------------------------------------------------ */

void q_sin_cos_q31(int32_t theta, int32_t *sin_out, int32_t *cos_out)
{
    /* the kernel at |theta| never negates INT32_MIN (cos even, sin odd); |INT32_MIN|
     * wraps to INT32_MIN = -180 degrees, where the kernel is exact */
    int32_t s;
    int32_t c;
    arm_sin_cos_q31(theta < 0 ? (int32_t)(0u - (uint32_t)theta) : theta, &s, &c);
    *sin_out = theta < 0 ? -s : s; /* s >= -5 LSB on [0, 180 degrees]: no overflow */
    *cos_out = c;
}

void q_sin_cos_rad(int32_t theta_q, int f, int32_t *sin_out, int32_t *cos_out)
{
    /* theta / pi in q31: round(theta INV_PI_Q32 / 2^(f + 1)), wrapped modulo 2^32 (the
     * angle is periodic), biased by 2^31 so that t < 2^31 is a negative angle */
    int64_t p = (int64_t)theta_q * INV_PI_Q32; /* |p| < 2^62 */
    uint32_t t = (uint32_t)(q_rshift_round(p, f + 1)) + 0x80000000u;
    int neg = t < 0x80000000u;
    uint32_t u = neg ? 0x80000000u - t : t - 0x80000000u; /* |angle|, 0 <= u <= 2^31 */
    int32_t s;
    int32_t c;
    arm_sin_cos_q31((q31_t)u, &s, &c); /* u = 2^31 is -180 degrees: the same node */
    *sin_out = neg ? -s : s;
    *cos_out = c;
}

/* --- tanh ------------------------------------------------------------------------------- */

#define TANH_STEP_BITS 8 /* table step 2^-8 [1] */
#define TANH_N 3072      /* table intervals: x in [0, 12] */

int32_t q_tanh(int32_t x_q, int f)
{
    uint32_t ax = x_q < 0 ? 0u - (uint32_t)x_q : (uint32_t)x_q;
    int32_t y;
    if (f >= TANH_STEP_BITS) {
        int s = f - TANH_STEP_BITS; /* fraction bits inside a segment */
        uint32_t i = ax >> s;
        if (i >= TANH_N) {
            y = INT32_MAX;
        } else {
            int32_t y0 = tanh_table_q31[i];
            int64_t d = (int64_t)(tanh_table_q31[i + 1] - y0) * (int64_t)(ax & ((1u << s) - 1));
            y = y0 + (int32_t)q_rshift_round(d, s);
        }
    } else {
        uint64_t i = (uint64_t)ax << (TANH_STEP_BITS - f);
        y = i >= TANH_N ? INT32_MAX : tanh_table_q31[i];
    }
    return x_q < 0 ? -y : y;
}

/* --- angles ----------------------------------------------------------------------------- */

int32_t q_pi(int f)
{
    return pi_q[f];
}

int32_t q_wrap_pi(int64_t theta_q, int f)
{
    int32_t pi = pi_q[f];
    if (f <= 28 && theta_q >= INT32_MIN && theta_q <= INT32_MAX) {
        /* 32-bit SDIV: 2 PI fits int32 */
        int32_t two_pi = 2 * pi;
        int32_t r = (int32_t)theta_q % two_pi; /* (-2 PI, 2 PI), sign of theta */
        if (r > pi) {
            r -= two_pi;
        } else if (r <= -pi) {
            r += two_pi;
        }
        return r;
    }
    int64_t two_pi = 2 * (int64_t)pi;
    int64_t r = theta_q % two_pi;
    if (r > pi) {
        r -= two_pi;
    } else if (r <= -pi) {
        r += two_pi;
    }
    return (int32_t)r;
}

int32_t q_unwrap_step(int32_t prev_raw, int32_t prev_cont, int32_t new_raw, int f,
                      uint32_t *counter)
{
    int64_t c = (int64_t)prev_cont + q_wrap_pi((int64_t)new_raw - prev_raw, f);
    if (c > INT32_MAX || c < INT32_MIN) {
        if (counter != 0) {
            q_count(counter);
        }
        return c > 0 ? INT32_MAX : INT32_MIN;
    }
    return (int32_t)c;
}
