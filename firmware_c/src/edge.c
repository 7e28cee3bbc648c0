/* float32 -> Q conversion at the HAL edge (edge.h), on the IEEE 754 bit pattern. */
#include "tasr/edge.h"

#include <string.h>

#include "tasr/qformats.h"
#include "tasr/qmath.h"

int32_t tasr_edge_q(float value, int f, uint32_t *counter)
{
    uint32_t bits;
    memcpy(&bits, &value, sizeof bits);
    int neg = (int)(bits >> 31);
    int exponent = (int)((bits >> 23) & 0xFF);
    uint32_t mantissa = bits & 0x7FFFFF;
    if (exponent == 0xFF) { /* inf saturates, NaN becomes 0; both are counted */
        q_count(counter);
        if (mantissa != 0) {
            return 0;
        }
        return neg ? INT32_MIN : INT32_MAX;
    }
    if (exponent == 0) {
        return 0; /* zero or subnormal: |v| 2^31 < 2^-95 rounds to 0 */
    }
    /* |v| 2^f = (2^23 + mantissa) 2^sh */
    uint64_t m = (uint64_t)mantissa | 0x800000u;
    int sh = exponent - 150 + f;
    uint64_t mag; /* round(|v| 2^f), half away from zero: floor(|x| + 1/2) */
    if (sh >= 9) {
        mag = (uint64_t)1 << 40; /* >= 2^32: beyond int32 either way */
    } else if (sh >= 0) {
        mag = m << sh;
    } else if (sh >= -25) {
        mag = (m >> -sh) + ((m >> (-sh - 1)) & 1);
    } else {
        mag = 0; /* |x| < 2^24 2^-26 = 1/4 */
    }
    if (neg) {
        if (mag > (uint64_t)1 << 31) {
            q_count(counter);
            return INT32_MIN;
        }
        return (int32_t)(0 - (int64_t)mag);
    }
    if (mag > INT32_MAX) {
        q_count(counter);
        return INT32_MAX;
    }
    return (int32_t)mag;
}

void tasr_edge_measurement(int64_t t_us, const float v[7], tasr_meas_q_t *m, uint32_t *sat)
{
    uint32_t *c = &sat[TASR_SAT_INPUT];
    m->t_us = t_us;
    m->x = tasr_edge_q(v[0], TASR_POS_FRAC, c);
    m->y = tasr_edge_q(v[1], TASR_POS_FRAC, c);
    m->z = tasr_edge_q(v[2], TASR_POS_FRAC, c);
    m->yaw = tasr_edge_q(v[3], TASR_ANGLE_FRAC, c);
    m->u = tasr_edge_q(v[4], TASR_VEL_FRAC, c);
    m->r = tasr_edge_q(v[5], TASR_VEL_FRAC, c);
    m->w = tasr_edge_q(v[6], TASR_VEL_FRAC, c);
}

void tasr_edge_reference(int64_t t_us, const float v[10], tasr_ref_q_t *r, uint32_t *sat)
{
    uint32_t *c = &sat[TASR_SAT_INPUT];
    r->t_us = t_us;
    r->x = tasr_edge_q(v[0], TASR_POS_FRAC, c);
    r->y = tasr_edge_q(v[1], TASR_POS_FRAC, c);
    r->z = tasr_edge_q(v[2], TASR_POS_FRAC, c);
    r->theta = tasr_edge_q(v[3], TASR_ANGLE_FRAC, c);
    r->u = tasr_edge_q(v[4], TASR_VEL_FRAC, c);
    r->r = tasr_edge_q(v[5], TASR_VEL_FRAC, c);
    r->w = tasr_edge_q(v[6], TASR_VEL_FRAC, c);
    r->u_dot = tasr_edge_q(v[7], TASR_DOT_FRAC, c);
    r->r_dot = tasr_edge_q(v[8], TASR_DOT_FRAC, c);
    r->w_dot = tasr_edge_q(v[9], TASR_DOT_FRAC, c);
}
