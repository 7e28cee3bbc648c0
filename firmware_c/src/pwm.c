/* PWM maps (see pwm.h; pwm.py is the specification). Integers only. */
#include "tasr/pwm.h"

#include "tasr/allocation.h"
#include "tasr/qmath.h"

static void count_at(uint32_t *sat, int offset)
{
    if (sat != 0) {
        q_count(&sat[offset]);
    }
}

int32_t tasr_esc_pulse(const tasr_pwm_params_t *p, int32_t F_q, uint32_t *sat)
{
    int64_t mag = F_q < 0 ? -(int64_t)F_q : F_q;
    if (mag > p->fm_q) {
        mag = p->fm_q;
        count_at(sat, TASR_PWM_SAT_ESC);
    }
    int64_t span = F_q > 0 ? p->esc_span_pos_us : p->esc_span_neg_us;
    /* round(sqrt(y / 4)) = (isqrt(floor(y)) + 1) >> 1 with y = 4 span^2 |F| / Fm, < 2^57 */
    uint64_t y = (uint64_t)(4 * span * span * mag) / (uint64_t)p->fm_q;
    int32_t n = (int32_t)((q_isqrt_u64(y) + 1) >> 1);
    if (n == 0) {
        return p->esc_neutral_us;
    }
    int32_t off = p->esc_deadband_us + n;
    return F_q > 0 ? p->esc_neutral_us + off : p->esc_neutral_us - off;
}

int32_t tasr_servo_pulse(const tasr_pwm_params_t *p, int32_t angle_q, uint32_t *sat)
{
    /* 4 rad: beyond every servo range, keeps the product below 2^55 */
    const int32_t lim = (int32_t)1 << (TASR_ALLOC_GAMMA_FRAC + 2);
    int64_t a = angle_q < -lim ? -lim : angle_q > lim ? lim : angle_q;
    int64_t pulse = p->servo_center_us + ((a * p->servo_k_q + ((int64_t)1 << 42)) >> 43);
    if (pulse > p->servo_max_us) {
        pulse = p->servo_max_us;
    } else if (pulse < p->servo_min_us) {
        pulse = p->servo_min_us;
    } else {
        return (int32_t)pulse;
    }
    count_at(sat, TASR_PWM_SAT_SERVO);
    return (int32_t)pulse;
}

int32_t tasr_ankle_pulse(const tasr_pwm_params_t *p, int32_t gamma_q, uint32_t *sat)
{
    int32_t lim = p->ankle_max_q;
    if (gamma_q > lim || gamma_q < -lim) {
        gamma_q = gamma_q > 0 ? lim : -lim;
        count_at(sat, TASR_PWM_SAT_ANKLE);
    }
    return tasr_servo_pulse(p, gamma_q, sat);
}

void tasr_pwm_frame(const tasr_pwm_params_t *p, const int32_t F_q[4], const int32_t gamma_q[4],
                    tasr_pwm_mode_t mode, uint32_t *sat, uint16_t pulses[TASR_PWM_CHANNELS])
{
    for (int i = 0; i < 4; i++) {
        if (mode == TASR_PWM_RUN) {
            pulses[i] = (uint16_t)tasr_esc_pulse(p, F_q[i], sat);
            pulses[4 + i] = (uint16_t)tasr_ankle_pulse(p, gamma_q[i], sat);
        } else {
            pulses[i] = (uint16_t)p->esc_neutral_us;
            pulses[4 + i] = (uint16_t)p->ankle_rest_us;
        }
    }
    for (int i = 0; i < TASR_PWM_POSE_CHANNELS; i++) {
        pulses[8 + i] = (uint16_t)p->pose_us[i];
    }
}
