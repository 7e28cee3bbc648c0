/* Tracking differentiator (see td.h): Eqs. 38-39 with Han's fhan. */
#include "tasr/td.h"

#include "tasr/qformats.h"
#include "tasr/qmath.h"

/* h0 (Q0.31) x2 (Q21) = Q52 -> y in Q26; h (Q0.31) v2 (Q21) = Q52 -> v1 in Q26 */
#define SHIFT_Y (31 + TASR_DOT_FRAC - TASR_VEL_FRAC)
#define SHIFT_V1 (31 + TASR_DOT_FRAC - TASR_VEL_FRAC)
#define SHIFT_V2 31                                  /* h (Q0.31) fh (Q21) = Q52 -> Q21 */
#define SHIFT_INV_Y (TASR_VEL_FRAC - TASR_DOT_FRAC) /* y / h0: Q26 -> Q21 */

void tasr_td_init(tasr_td_state_t *s, int32_t v)
{
    s->v1 = v;
    s->v2 = 0;
}

int64_t tasr_fhan(const tasr_td_params_t *p, int32_t x1, int32_t x2, uint32_t *counter)
{
    int32_t y = q_sat_round(q_mac(q_lsl(x1, SHIFT_Y), p->h0_q, x2), SHIFT_Y, counter); /* Q26 */
    int64_t ay = y < 0 ? -(int64_t)y : y; /* |y| <= 2^31 */
    int64_t a;
    if (ay > p->d0_q) {
        /* a0 = sqrt(d^2 + 8R|y|): Q42 -> Q21, floor root; the sum stays below 2^63 */
        int64_t inside = q_acc_add(p->d_sq, (int64_t)p->r8_q * ay);
        int64_t a0 = q_isqrt_u64((uint64_t)inside);
        int64_t half = q_rshift_round(a0 - p->d_q, 1); /* (a0 - d) / 2 [Q21] */
        a = y > 0 ? x2 + half : x2 - half;              /* int64: only compared */
    } else {
        a = x2 + q_rshift_round(q_mac(0, p->inv_h0_q, y), p->inv_h0_frac + SHIFT_INV_Y);
    }
    if (-(int64_t)p->d_q <= a && a <= p->d_q) {
        /* -a / h0 = -R a / d; |a| <= d fits int32 */
        return q_rshift_round(q_mac(0, -p->inv_h0_q, (int32_t)a), p->inv_h0_frac);
    }
    return a > 0 ? -(int64_t)p->r_q : p->r_q; /* -R sign(a) */
}

void tasr_td_step(const tasr_td_params_t *p, tasr_td_state_t *s, int32_t v, uint32_t *sat)
{
    uint32_t *cnt = sat + p->sat_index;
    int32_t v1 = s->v1;
    int32_t v2 = s->v2;
    for (int32_t k = 0; k < p->steps; k++) {
        int32_t x1 = q_sat_clamp((int64_t)v1 - v, INT32_MIN, INT32_MAX, &cnt[2]); /* Eq. 38 */
        int64_t fh = tasr_fhan(p, x1, v2, &cnt[2]);
        /* Eq. 39 (typo corrected): both updates from v1(k), v2(k). |fh| < 2^32. */
        int32_t v1_next = q_sat_round(q_mac(q_lsl(v1, SHIFT_V1), p->h_q, v2), SHIFT_V1, &cnt[0]);
        int32_t v2_next =
            q_sat_round(q_acc_add(q_lsl(v2, SHIFT_V2), (int64_t)p->h_q * fh), SHIFT_V2, &cnt[1]);
        v1 = v1_next;
        v2 = v2_next;
    }
    s->v1 = v1;
    s->v2 = v2;
}
