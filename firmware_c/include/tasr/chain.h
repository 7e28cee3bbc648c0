/* The full fixed-point control chain: control law -> thrust allocation -> PWM.
 *
 * The C form of firmware_py/stm32/chain.py. Per tick, all in integers: the control law
 * gives the saturated tau; the allocation turns it into four jet thrusts and four ankle
 * angles and returns the ACHIEVED tau = B(gamma) F, which the LESO is updated with
 * (SPEC 7: the tau actually applied); the PWM map gives the 18 compare values. The
 * allocation is allocate_step_q's, with the reversal hold and its branch state.
 */
#ifndef TASR_CHAIN_H
#define TASR_CHAIN_H

#include <stdint.h>

#include "tasr/allocation.h"
#include "tasr/control.h"
#include "tasr/pwm.h"

#define TASR_CHAIN_ALLOC_COUNTERS 0 /* counters[0..2]: surge, heave, yaw reduced */
#define TASR_CHAIN_PWM_COUNTERS TASR_ALLOC_N_SAT /* counters[3..5]: ESC, ankle, servo */
#define TASR_CHAIN_N_COUNTERS (TASR_ALLOC_N_SAT + TASR_PWM_N_SAT)

typedef struct {
    tasr_law_params_t law;
    tasr_alloc_params_t alloc;
    tasr_pwm_params_t pwm;
} tasr_chain_params_t;

typedef struct {
    tasr_control_state_t law;
    tasr_branch_state_t branch;               /* the reversal hold's memory */
    uint32_t counters[TASR_CHAIN_N_COUNTERS]; /* sticky: allocation, then PWM */
    uint32_t allocation_reduced_ticks;        /* ticks in which the allocation reduced tau */
} tasr_chain_state_t;

/* One tick: control step, allocation, PWM frame (RUN), LESO update with the achieved tau. */
void tasr_chain_tick(const tasr_chain_params_t *p, tasr_chain_state_t *s, const tasr_meas_q_t *m,
                     const tasr_ref_q_t *ref, tasr_control_out_t *out, tasr_allocation_t *alloc,
                     uint16_t pulses[TASR_PWM_CHANNELS]);

#endif /* TASR_CHAIN_H */
