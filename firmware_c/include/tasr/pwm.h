/* The 18 PWM channels: thrusts and angles -> timer compare values (pulse widths in us).
 *
 * The C twin of firmware_py/stm32/pwm.py. Every channel runs at 50 Hz with 1 us
 * resolution: the timer counts at 1 MHz and the compare value IS the pulse width.
 *
 *     ch  0..3   ESC of water jet 1..4   1100-1900 us, 1500 neutral, pulse = f(F_i)
 *     ch  4..7   ankle servo 1..4        500-2500 us = +-90 deg, gamma clamped to +-pi/6
 *     ch  8..11  hip servo 1..4          "H" pose, held
 *     ch 12..15  knee servo 1..4         "H" pose, held
 *     ch 16..17  lower-shell servos      held open (or closed)
 *
 * ESC: n = round(span sqrt(|F| / Fm)) exactly; p = neutral if n = 0, else
 * neutral +- (deadband + n). Servo: p = center + round(theta 2000 / pi), clamped.
 */
#ifndef TASR_PWM_H
#define TASR_PWM_H

#include <stdint.h>

#define TASR_PWM_CHANNELS 18
#define TASR_PWM_PERIOD_US 20000 /* [us] 50 Hz frame */
#define TASR_PWM_POSE_CHANNELS 10 /* ch 8..17: hips, knees, shells */

/* Counter offsets (sat[index + TASR_PWM_SAT_*]). */
enum {
    TASR_PWM_SAT_ESC = 0,   /* |F| above Fm: clamped to full thrust */
    TASR_PWM_SAT_ANKLE = 1, /* |gamma| above the ankle limit: clamped to the stop */
    TASR_PWM_SAT_SERVO = 2, /* a servo pulse outside the servo range: clamped */
    TASR_PWM_N_SAT = 3
};

typedef enum {
    TASR_PWM_RUN = 0,     /* ESCs and ankles from the allocation, the rest hold the pose */
    TASR_PWM_FAILSAFE = 1 /* ESCs neutral, ankles at 0 rad, every other servo holds the pose */
} tasr_pwm_mode_t;

/* Calibration and pose (the integer fields of pwm.PwmParams). */
typedef struct {
    int32_t esc_neutral_us;  /* [us] zero thrust */
    int32_t esc_deadband_us; /* [us] half-width of the ESC's dead band */
    int32_t esc_span_pos_us; /* [us] max - neutral - deadband (375) */
    int32_t esc_span_neg_us; /* [us] neutral - min - deadband (375) */
    int32_t fm_q;            /* Q8.23 [N] Fm, |F| at full pulse */
    int32_t servo_min_us;    /* [us] -90 deg */
    int32_t servo_center_us; /* [us] 0 deg */
    int32_t servo_max_us;    /* [us] +90 deg */
    int32_t servo_k_q;       /* [us/rad] Q10.21: round(2000 / pi 2^21) */
    int32_t ankle_max_q;     /* Q9.22 [rad] ankle limit */
    int32_t ankle_rest_us;   /* [us] ankles in FAILSAFE (0 rad) */
    int32_t pose_us[TASR_PWM_POSE_CHANNELS]; /* [us] ch 8..17 */
} tasr_pwm_params_t;

/* ESC pulse [us] for a thrust F in Q8.23 [N]; |F| > Fm is clamped and counted. */
int32_t tasr_esc_pulse(const tasr_pwm_params_t *p, int32_t F_q, uint32_t *sat);

/* Servo pulse [us] for an angle in Q9.22 [rad]: center + round(theta 2000 / pi), clamped. */
int32_t tasr_servo_pulse(const tasr_pwm_params_t *p, int32_t angle_q, uint32_t *sat);

/* Ankle pulse [us] for gamma in Q9.22 [rad], gamma clamped to the ankle limit (counted). */
int32_t tasr_ankle_pulse(const tasr_pwm_params_t *p, int32_t gamma_q, uint32_t *sat);

/* The 18 compare values [us] of one tick from four thrusts (Q8.23) and four ankle angles
 * (Q9.22); in FAILSAFE they are ignored. Clamps count at sat[TASR_PWM_SAT_*] (may be NULL). */
void tasr_pwm_frame(const tasr_pwm_params_t *p, const int32_t F_q[4], const int32_t gamma_q[4],
                    tasr_pwm_mode_t mode, uint32_t *sat, uint16_t pulses[TASR_PWM_CHANNELS]);

#endif /* TASR_PWM_H */
