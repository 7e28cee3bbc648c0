/* Bit-exact ports of the CMSIS-DSP 1.16.2 kernels the firmware uses (CMSIS's own
 * truncating arithmetic and quirks included; docs/fixed_point.md, "CMSIS-DSP kernels").
 * A build that links the vendor's CMSIS-DSP defines TASR_USE_CMSIS_DSP and leaves this
 * file out. The tables are generated from firmware_py/stm32/qtables.py at build time. */
#include "tasr/qmath.h"

#ifndef TASR_USE_CMSIS_DSP

#include "qtables_gen.h"

#define SINCOS_DN 0x1921FB5 /* 2 pi / 512 in q31: CMSIS's "Dn", the table step */

static int32_t clip_q63_to_q31(int64_t x)
{
    return x > INT32_MAX ? INT32_MAX : x < INT32_MIN ? INT32_MIN : (int32_t)x;
}

/* CMSIS's negation of a table entry in int32: -INT32_MIN wraps to INT32_MIN (the -90
 * degree defect of the cosine branch, reproduced). */
static int32_t neg_wrap32(int32_t v)
{
    return (int32_t)(0u - (uint32_t)v);
}

/* Cubic Hermite interpolation between table nodes f1, f2 with slopes d1, d2; fract in
 * [0, 2^31) is the position inside the interval. Horner form, truncating shifts. */
static int32_t hermite(int64_t fract, int32_t f1, int32_t f2, int32_t d1, int32_t d2)
{
    int32_t df = f2 - f1; /* |df| < 2^25: adjacent nodes */
    int64_t temp = (int64_t)SINCOS_DN * ((int64_t)d1 + d2);
    temp = temp - (int64_t)df * ((int64_t)1 << 32);
    temp = fract * (temp >> 31);
    temp = temp + ((3 * (int64_t)df * ((int64_t)1 << 31)) - (d2 + (int64_t)d1 * 2) * SINCOS_DN);
    temp = fract * (temp >> 31);
    temp = temp + (int64_t)d1 * SINCOS_DN;
    temp = fract * (temp >> 31);
    return clip_q63_to_q31((temp >> 31) + (int64_t)f1);
}

void arm_sin_cos_q31(q31_t theta, q31_t *sin_out, q31_t *cos_out)
{
    uint32_t u = (uint32_t)theta;
    uint32_t index_s = u >> 23; /* 512 intervals over [-pi, pi) */
    uint32_t index_c = (index_s + 128) & 0x1FF;
    int64_t fract = (int64_t)((u & 0x7FFFFF) << 8);

    *cos_out = hermite(fract, sin_table_q31[index_c], sin_table_q31[index_c + 1],
                       neg_wrap32(sin_table_q31[index_s]), neg_wrap32(sin_table_q31[index_s + 1]));
    *sin_out = hermite(fract, sin_table_q31[index_s], sin_table_q31[index_s + 1],
                       sin_table_q31[index_c], sin_table_q31[index_c + 1]);
}

arm_status arm_sqrt_q31(q31_t in, q31_t *out)
{
    if (in <= 0) {
        *out = 0;
        return in == 0 ? ARM_MATH_SUCCESS : ARM_MATH_ARGUMENT_ERROR;
    }
    int sign_bits = __builtin_clz((uint32_t)in) - 1;
    int sh = sign_bits - (sign_bits & 1); /* even normalization shift: x in [0.25, 1) */
    int64_t n = (int64_t)in << sh;        /* in > 0: no sign issue */
    int64_t v = sqrt_init_lut_q28[(n >> 26) - 8];
    for (int i = 0; i < 3; i++) { /* Newton: v <- v (3 - x v^2) / 2, Q3.28 */
        int64_t t = (v * v) >> 28;
        t = (n * t) >> 31;
        v = (v * (0x30000000 - t)) >> 29;
    }
    *out = (q31_t)(((n * v) >> 28) >> (sh >> 1));
    return ARM_MATH_SUCCESS;
}

void arm_mult_q31(const q31_t *a, const q31_t *b, q31_t *dst, uint32_t block_size)
{
    for (uint32_t i = 0; i < block_size; i++) {
        int64_t p = ((int64_t)a[i] * b[i]) >> 32;
        p = p > 0x3FFFFFFF ? 0x3FFFFFFF : p < -0x40000000 ? -0x40000000 : p; /* __SSAT(., 31) */
        dst[i] = (q31_t)(p * 2);
    }
}

void arm_add_q31(const q31_t *a, const q31_t *b, q31_t *dst, uint32_t block_size)
{
    for (uint32_t i = 0; i < block_size; i++) {
        dst[i] = q_add(a[i], b[i]);
    }
}

void arm_sub_q31(const q31_t *a, const q31_t *b, q31_t *dst, uint32_t block_size)
{
    for (uint32_t i = 0; i < block_size; i++) {
        dst[i] = q_sub(a[i], b[i]);
    }
}

#endif /* TASR_USE_CMSIS_DSP */
