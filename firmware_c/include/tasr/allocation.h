/* Thrust allocation in fixed point: tau = (tau_u, tau_w, tau_r) -> jet thrusts F, ankle
 * angles gamma ("H" mode, Eqs. 1-2 with the lever arm l, SPEC 1).
 *
 * The C twin of allocation.allocate_q (firmware_py/stm32/allocation.py explains the
 * geometry and the priority: yaw, then heave, then surge, with a slack on heave). With
 * h_i = F_i cos(gamma_i), v_i = F_i sin(gamma_i) and m = tau_r / l:
 *
 *     h1 - h2 = (m - tau_u) / 2     h3 - h4 = (m + tau_u) / 2     sum v_i = -tau_w
 *
 * A pair with horizontal difference a gives at most P(a) of heave; the allocation scans
 * at most 9 breakpoints of H(tau_u, m) = P(|A12|) + P(|A34|) and finds one root (exact
 * interpolation on affine pieces, 27 bisection steps on circle-limited ones).
 *
 * tasr_allocate is allocate_q, one tick without memory; tasr_allocate_step is
 * allocate_step_q, what the firmware runs: with the reversal hold, which keeps the lower
 * branch of H (|tau_u| + |m| <= 2 hc, each pair's jets pushing the same way) while heave is
 * short and surge asks beyond it, for at most reversal_hold_ticks consecutive ticks, and
 * only where that costs no heave (16 LSB), so that two jets do not reverse back and forth.
 */
#ifndef TASR_ALLOCATION_H
#define TASR_ALLOCATION_H

#include <stdint.h>

#define TASR_N_JETS 4
#define TASR_ALLOC_FORCE_FRAC 23 /* Q8.23 [N] forces inside the allocator and F */
#define TASR_ALLOC_GAMMA_FRAC 22 /* Q9.22 [rad] ankle angles */
#define TASR_ALLOC_BISECT_STEPS 27 /* 3.8 N 2^23 < 2^27 LSB: the bisection ends at 1 LSB */
#define TASR_ALLOC_TIE_LSB 3     /* [Q8.23 LSB] capacities this close are a tie */
/* [Q8.23 LSB] 1.9 uN: the branches' best heave differ by rounding alone below this (6 LSB
 * at |m| = 0: t 2hc against the thrust circle's sqrt), so holding costs no heave */
#define TASR_ALLOC_HOLD_TIE_LSB 16

/* Counter offsets (sat[index + TASR_ALLOC_SAT_*]). */
enum {
    TASR_ALLOC_SAT_SURGE = 0, /* tau_u reduced: horizontal budget or heave priority */
    TASR_ALLOC_SAT_HEAVE = 1, /* tau_w reduced: beyond the heave capacity */
    TASR_ALLOC_SAT_YAW = 2,   /* tau_r reduced: |tau_r| > 4 Fm l */
    TASR_ALLOC_N_SAT = 3
};

/* Integer constants (allocation.AllocParamsQ, from allocation.quantize_params). */
typedef struct {
    int32_t force_frac_bits;  /* f of tau_u, tau_w (in and out) */
    int32_t moment_frac_bits; /* f of tau_r (in and out) */
    int32_t fm;               /* Q8.23 [N] Fm, |F_i| <= Fm */
    int32_t hc;               /* Q8.23 [N] hc = Fm cos(gamma_max) */
    int64_t fm4_sq;           /* Q17.46 [N^2] 4 Fm^2 */
    int32_t t_q30;            /* Q1.30 t = tan(gamma_max) */
    int32_t t_q31;            /* Q0.31 t */
    int32_t inv_2t;           /* Q8.23 1 / (2 t) */
    int32_t inv_l;            /* Q8.23 [1/m] 1 / l */
    int32_t l_q31;            /* Q0.31 [m] l */
    int32_t gamma_max;        /* Q9.22 [rad] gamma_max */
    int32_t heave_over_surge; /* stage 3 order: heave before surge (1) or surge kept (0) */
    int32_t heave_slack;      /* Q8.23 [N] heave shortfall accepted before surge is given up */
    int32_t reversal_hold_ticks; /* [ticks] the lower branch held while heave is short */
} tasr_alloc_params_t;

/* The reversal hold's memory between ticks (allocation.BranchState). */
typedef struct {
    int32_t upper;      /* the last allocation was on the upper branch (|u| + |m| > 2 hc) */
    int32_t held_ticks; /* consecutive ticks the upper branch was asked for and refused */
} tasr_branch_state_t;

/* Result: F in Q8.23 [N], gamma in Q9.22 [rad], the ACHIEVED tau = B(gamma) F in the
 * input formats, and which components were reduced. */
typedef struct {
    int32_t F_q[TASR_N_JETS];
    int32_t gamma_q[TASR_N_JETS];
    int32_t tau_u_q;
    int32_t tau_w_q;
    int32_t tau_r_q;
    int32_t sat_surge;
    int32_t sat_heave;
    int32_t sat_yaw;
} tasr_allocation_t;

/* atan of a Q0.31 x in [-1, 1), in Q0.31 radians: odd polynomial of degree 17. */
int32_t tasr_atan_q31(int32_t x_q31);

/* Allocate tau (tau_u, tau_w in Q(31-f).f [N], tau_r in Q(31-m).m [N m]), one tick
 * without memory (allocation.allocate_q). Each flag set increments sat[TASR_ALLOC_SAT_*]
 * when sat is not NULL. Never fails on data. */
void tasr_allocate(const tasr_alloc_params_t *q, int32_t tau_u_q, int32_t tau_w_q,
                   int32_t tau_r_q, uint32_t *sat, tasr_allocation_t *out);

/* The same with the reversal hold (allocation.allocate_step_q): *state is read and
 * replaced by the next tick's. */
void tasr_allocate_step(const tasr_alloc_params_t *q, tasr_branch_state_t *state,
                        int32_t tau_u_q, int32_t tau_w_q, int32_t tau_r_q, uint32_t *sat,
                        tasr_allocation_t *out);

#endif /* TASR_ALLOCATION_H */
