/* Tracking differentiator with Han's fhan in fixed point (SPEC 6, Eqs. 36-39; Han 2009).
 *
 * The C twin of firmware_py/stm32/td_q.py. v and v1 are Q5.26, the derivative v2 and
 * fhan Q10.21. fhan needs no division: with d = R h0, -R a / d = -a / h0, and y / h0 is a
 * product with the constant 1/h0; its square root is the exact floor root of an int64
 * (d^2 + 8 R |y|, Q20.42).
 */
#ifndef TASR_TD_H
#define TASR_TD_H

#include <stdint.h>

/* Integer constants of one TD (td_q.TdParamsQ). */
typedef struct {
    int32_t h_q;         /* h [s] in Q0.31, the integration step (0.01 s) */
    int32_t h0_q;        /* h0 [s] in Q0.31, fhan's filter factor */
    int32_t inv_h0_q;    /* 1/h0 [1/s] with inv_h0_frac fraction bits */
    int32_t inv_h0_frac; /* fraction bits of inv_h0_q */
    int32_t d_q;         /* d = R h0 [unit/s] in Q10.21 */
    int64_t d_sq;        /* d_q^2 (Q20.42): d^2 exactly as the root sees it */
    int32_t d0_q;        /* d0 = h0 d [unit] in Q5.26 */
    int32_t r8_q;        /* 8R [unit/s^2] in Q15.16, so that 8R|y| is Q20.42 */
    int32_t r_q;         /* R [unit/s^2] in Q10.21, fhan's bound */
    int32_t steps;       /* TD steps per control tick (2: h = 0.01 s, T = 0.02 s) */
    int32_t sat_index;   /* first of the TD's 3 counters (v1, v2, fhan arguments) */
} tasr_td_params_t;

/* v1 [Q5.26] tracks the signal, v2 [Q10.21] its derivative. */
typedef struct {
    int32_t v1;
    int32_t v2;
} tasr_td_state_t;

/* Start on the signal's first value (Q5.26) with zero derivative. */
void tasr_td_init(tasr_td_state_t *s, int32_t v);

/* Han's fhan(x1, x2, R, h0) in Q10.21 for x1 in Q5.26, x2 in Q10.21; a clamped
 * y = x1 + h0 x2 counts at *counter. */
int64_t tasr_fhan(const tasr_td_params_t *p, int32_t x1, int32_t x2, uint32_t *counter);

/* One control tick: p->steps steps of Eqs. 38-39 with v (Q5.26) held.
 * Counters sat[p->sat_index + 0..2]: v1, v2, fhan arguments. */
void tasr_td_step(const tasr_td_params_t *p, tasr_td_state_t *s, int32_t v, uint32_t *sat);

#endif /* TASR_TD_H */
