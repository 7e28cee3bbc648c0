/* Control law -> allocation -> PWM, the achieved tau fed back to the LESO (chain.h). */
#include "tasr/chain.h"

void tasr_chain_tick(const tasr_chain_params_t *p, tasr_chain_state_t *s, const tasr_meas_q_t *m,
                     const tasr_ref_q_t *ref, tasr_control_out_t *out, tasr_allocation_t *alloc,
                     uint16_t pulses[TASR_PWM_CHANNELS])
{
    tasr_control_step(&p->law, &s->law, m, ref, out);
    tasr_allocate_step(&p->alloc, &s->branch, out->tau_u, out->tau_w, out->tau_r,
                       &s->counters[TASR_CHAIN_ALLOC_COUNTERS], alloc);
    if ((alloc->sat_surge || alloc->sat_heave || alloc->sat_yaw) &&
        s->allocation_reduced_ticks != UINT32_MAX) {
        s->allocation_reduced_ticks++;
    }
    tasr_pwm_frame(&p->pwm, alloc->F_q, alloc->gamma_q, TASR_PWM_RUN,
                   &s->counters[TASR_CHAIN_PWM_COUNTERS], pulses);
    tasr_observer_step(&p->law, &s->law, alloc->tau_u_q, alloc->tau_w_q, alloc->tau_r_q, m->gaps);
}
