/* Linear extended state observer in fixed point, one channel (SPEC 7, Eqs. 42-45).
 *
 * The C twin of firmware_py/stm32/leso_q.py. Per channel: z1 in the format of the
 * measurement y (Q8.23 m, or Q9.22 rad for yaw), z2 in Q5.26, z3 in Q10.21, the
 * innovation e = z1 - y in Q3.28. Each update of Eq. 44 is ONE int64 accumulator:
 *
 *     z1 <- round((z1 2^G1 + [T] z2 + [-T b1] e) / 2^G1)
 *     z2 <- round((z2 2^G2 + [T] z3 + [-T b2] e + [T b] tau) / 2^G2)
 *     z3 <- round((z3 2^G3 + [-T b3] e) / 2^G3)
 *
 * each bracketed constant stored with the fraction bits that put its product in the
 * accumulator's Q(f_out + G) (binding.params_q chooses G and the constants). The first
 * sample after n missed ticks is corrected with gap_nb's constants for n in place of
 * -T beta1, -T beta2, -T beta3 (reference.leso.gap_gains).
 */
#ifndef TASR_LESO_H
#define TASR_LESO_H

#include <stdint.h>

/* [ticks] the longest run of missed samples with gains of its own (qformats.LESO_GAP_MAX) */
#define TASR_LESO_GAP_MAX 32

/* Integer constants of one channel (leso_q.LesoParamsQ). */
typedef struct {
    int32_t y_frac;    /* fraction bits of y and z1 (23: m, 22: rad) */
    int32_t tau_frac;  /* fraction bits of the applied tau (23: N, 28: N m) */
    int32_t modular;   /* z1 and y wrap modulo 2^32 (surge arc length) */
    int32_t wrap;      /* wrap the innovation to (-pi, pi] (yaw) */
    int32_t g1;        /* guard bits of the z1 accumulator */
    int32_t t1;        /* T [s] for z2 */
    int32_t nb1;       /* -T beta1 [-] for e */
    int32_t g2;        /* guard bits of the z2 accumulator */
    int32_t t2;        /* T [s] for z3 */
    int32_t nb2;       /* -T beta2 [1/s] for e */
    int32_t tb;        /* T b for tau */
    int32_t g3;        /* guard bits of the z3 accumulator */
    int32_t nb3;       /* -T beta3 [1/s^2] for e */
    int32_t sat_index; /* first of the channel's 4 counters (e, z1, z2, z3) */
    /* -K1, -K2, -K3 (formats of nb1, nb2, nb3) of gaps 1..TASR_LESO_GAP_MAX, gap n at 3(n-1) */
    int32_t gap_nb[3 * TASR_LESO_GAP_MAX];
} tasr_leso_params_t;

/* Observer state: z1 (format of y), z2 [Q5.26], z3 [Q10.21]. */
typedef struct {
    int32_t z1;
    int32_t z2;
    int32_t z3;
} tasr_leso_state_t;

/* Start the observer at the first measurement, at rest, with no disturbance. */
void tasr_leso_init(tasr_leso_state_t *s, int32_t y);

/* e = z1 - y in Q3.28 (Eq. 44), clamped to +-8 and counted at *counter. */
int32_t tasr_leso_innovation(const tasr_leso_params_t *p, int32_t z1, int32_t y,
                             uint32_t *counter);

/* One forward-Euler step of Eq. 44 with measurement y and applied input tau; gap: the
 * ticks missed before this sample (> 0: gap_nb's constants of min(gap, GAP_MAX)).
 * Counters sat[p->sat_index + 0..3]: innovation, z1, z2, z3. */
void tasr_leso_step(const tasr_leso_params_t *p, tasr_leso_state_t *s, int32_t y, int32_t tau,
                    int32_t gap, uint32_t *sat);

#endif /* TASR_LESO_H */
