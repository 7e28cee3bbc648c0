/* LESO, one channel: Eq. 44 in one int64 accumulator per state (see leso.h). */
#include "tasr/leso.h"

#include "tasr/qformats.h"
#include "tasr/qmath.h"

void tasr_leso_init(tasr_leso_state_t *s, int32_t y)
{
    s->z1 = y;
    s->z2 = 0;
    s->z3 = 0;
}

int32_t tasr_leso_innovation(const tasr_leso_params_t *p, int32_t z1, int32_t y,
                             uint32_t *counter)
{
    int64_t e;
    if (p->modular) {
        e = q_wrap32((int64_t)z1 - y); /* exact while |z1 - y| < 256 m */
    } else if (p->wrap) {
        e = q_wrap_pi((int64_t)z1 - y, p->y_frac);
    } else {
        e = (int64_t)z1 - y;
    }
    return q_sat_clamp(q_lsl(e, TASR_INNOV_FRAC - p->y_frac), INT32_MIN, INT32_MAX, counter);
}

void tasr_leso_step(const tasr_leso_params_t *p, tasr_leso_state_t *s, int32_t y, int32_t tau,
                    int32_t gap, uint32_t *sat)
{
    uint32_t *cnt = sat + p->sat_index;
    int32_t e = tasr_leso_innovation(p, s->z1, y, &cnt[0]);
    int32_t nb1 = p->nb1;
    int32_t nb2 = p->nb2;
    int32_t nb3 = p->nb3;
    if (gap > 0) { /* a gap past the table takes its last entry */
        int32_t n = gap < TASR_LESO_GAP_MAX ? gap : TASR_LESO_GAP_MAX;
        const int32_t *k = &p->gap_nb[3 * (n - 1)];
        nb1 = k[0];
        nb2 = k[1];
        nb3 = k[2];
    }
    /* z1 + T (z2 - beta1 e) */
    int64_t acc1 = q_mac(q_mac(q_lsl(s->z1, p->g1), p->t1, s->z2), nb1, e);
    int32_t z1;
    if (p->modular) {
        z1 = q_wrap32(q_rshift_round(acc1, p->g1)); /* arc length: modulo 2^32 by design */
    } else {
        z1 = q_sat_round(acc1, p->g1, &cnt[1]);
    }
    /* z2 + T (z3 - beta2 e + b tau) */
    int64_t acc2 = q_mac(q_mac(q_mac(q_lsl(s->z2, p->g2), p->t2, s->z3), nb2, e), p->tb, tau);
    int32_t z2 = q_sat_round(acc2, p->g2, &cnt[2]);
    /* z3 - T beta3 e */
    int32_t z3 = q_sat_round(q_mac(q_lsl(s->z3, p->g3), nb3, e), p->g3, &cnt[3]);
    s->z1 = z1;
    s->z2 = z2;
    s->z3 = z3;
}
