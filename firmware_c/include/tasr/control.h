/* The control tick of the STM32F4 firmware in fixed point (SPEC 3-7).
 *
 * The C twin of firmware_py/stm32/control_q.py: the same equations in the same order,
 * on int32 signals in the Q formats of qformats.h.
 *
 * 1. tasr_control_step: yaw unwrap, arc length (Eq. 45), body errors (Eq. 15), outer loop
 *    r_d -> TD_r -> u_d -> TD_u, w_d (Eq. 24), inner loop (Eq. 46, or Eq. 34 for BSC)
 *    with the LESO estimates z(k), output saturation.
 * 2. tasr_observer_step: the LESO update z(k+1) with the tau actually applied.
 *
 * Every equation is one int64 accumulator (tasr_lin_t): base 2^G + sum c_i x_i, rounded
 * once and clamped (counted) into its int32 format; divisions by a3, b3, c3 and k3 are
 * multiplications by reciprocals folded into the constants. Step functions on explicit
 * state: the state struct is read, then overwritten with the next state; the sticky
 * saturation counters live in it.
 */
#ifndef TASR_CONTROL_H
#define TASR_CONTROL_H

#include <stdint.h>

#include "tasr/leso.h"
#include "tasr/qformats.h"
#include "tasr/td.h"

/* Which control law runs (reference.params.ControllerKind). */
typedef enum {
    TASR_TDS_LESO_BSC = 0, /* the paper's controller: Eq. 46 + TDs + LESO */
    TASR_LESO_BSC = 1,     /* LESO + Eq. 46, r_d_dot by Eq. 26, u_d_dot by backward difference */
    TASR_BSC = 2           /* baseline Eq. 34: true velocities, backward differences */
} tasr_controller_kind_t;

#define TASR_LIN_MAX_TERMS 5

/* Constants of one accumulator: out = clamp(round((base 2^g + sum c_i x_i) / 2^g)). */
typedef struct {
    int32_t g;                     /* guard bits: the accumulator is Q(f_out + g) */
    int32_t c[TASR_LIN_MAX_TERMS]; /* int32 constants, c_i with f_out + g - f(x_i) bits */
} tasr_lin_t;

/* Every integer constant of the law (control_q.LawParamsQ; binding.params_q builds them). */
typedef struct {
    int32_t kind;                 /* tasr_controller_kind_t */
    tasr_leso_params_t leso_u;    /* surge, omega0 = 35: modular z1 (arc length) */
    tasr_leso_params_t leso_r;    /* yaw, omega0 = 24: wrapped innovation */
    tasr_leso_params_t leso_w;    /* heave, omega0 = 30 */
    tasr_td_params_t td_u;        /* TD of u_d: R0 = 10, h0 = 0.08 */
    tasr_td_params_t td_r;        /* TD of r_d: R1 = 10, h1 = 0.06 */
    tasr_lin_t r_d;               /* Eq. 24b -> Q26 */
    tasr_lin_t x_bar;             /* Eq. 17 -> Q23 */
    tasr_lin_t u_d;               /* Eq. 24a -> Q26 */
    tasr_lin_t w_d;               /* Eq. 24c -> Q26 */
    tasr_lin_t w_d_dot;           /* w_d_dot -> Q21 */
    tasr_lin_t diff;              /* backward difference -> Q21 */
    tasr_lin_t r_d_dot;           /* Eq. 26 -> Q21 */
    tasr_lin_t tau_u;             /* Eq. 46a -> Q23 */
    tasr_lin_t tau_r;             /* Eq. 46b -> Q28 */
    tasr_lin_t tau_w;             /* Eq. 46c -> Q23 */
    tasr_lin_t bsc_u;             /* Eq. 34a -> Q23 */
    tasr_lin_t bsc_r;             /* Eq. 34b -> Q28 */
    tasr_lin_t bsc_w;             /* Eq. 34c -> Q23 */
    int32_t tau_u_max;            /* [N] actuator bound, Q8.23 */
    int32_t tau_w_max;            /* [N] Q8.23 */
    int32_t tau_r_max;            /* [N m] Q3.28 */
} tasr_law_params_t;

/* One tick's measurements as the HAL delivers them (control_q.MeasurementQ). */
typedef struct {
    int64_t t_us; /* [us] */
    int32_t x;    /* [m] Q8.23 position fix */
    int32_t y;    /* [m] Q8.23 */
    int32_t z;    /* [m] Q8.23 pressure-sensor z (z up) */
    int32_t yaw;  /* [rad] Q9.22 IMU yaw in (-pi, pi] */
    int32_t u;    /* [m/s] Q5.26 true velocities: BSC baseline only */
    int32_t r;    /* [rad/s] Q5.26 */
    int32_t w;    /* [m/s] Q5.26 */
    int32_t gaps[3]; /* [ticks] surge, yaw, heave: missed ticks before this sample */
} tasr_meas_q_t;

/* One reference sample (control_q.ReferenceQ). */
typedef struct {
    int64_t t_us;  /* [us] */
    int32_t x;     /* [m] Q8.23 */
    int32_t y;     /* [m] Q8.23 */
    int32_t z;     /* [m] Q8.23 */
    int32_t theta; /* [rad] Q9.22, continuous */
    int32_t u;     /* [m/s] Q5.26 u_ref */
    int32_t r;     /* [rad/s] Q5.26 r_ref */
    int32_t w;     /* [m/s] Q5.26 w_ref */
    int32_t u_dot; /* [m/s^2] Q10.21 */
    int32_t r_dot; /* [rad/s^2] Q10.21 */
    int32_t w_dot; /* [m/s^2] Q10.21 */
} tasr_ref_q_t;

/* The law's static state between ticks (control_q.ControlStateQ). All zero: not started. */
typedef struct {
    int32_t started;
    int32_t yaw_raw_prev; /* [rad] Q9.22 last IMU reading */
    int32_t theta;        /* [rad] Q9.22 continuous yaw */
    int32_t s;            /* [m] Q8.23 arc length, MODULAR (wraps every 512 m) */
    int32_t x_prev;       /* [m] Q8.23 last position fix */
    int32_t y_prev;       /* [m] Q8.23 */
    int32_t z;            /* [m] Q8.23 last depth-sensor z */
    tasr_leso_state_t leso_u;
    tasr_leso_state_t leso_r;
    tasr_leso_state_t leso_w;
    tasr_td_state_t td_u;
    tasr_td_state_t td_r;
    int32_t u_d_prev;         /* [m/s] Q5.26 for backward differences */
    int32_t r_d_prev;         /* [rad/s] Q5.26 */
    uint32_t sat[TASR_N_SAT]; /* sticky saturation counters (enum tasr_sat) */
} tasr_control_state_t;

/* One tick's command and internals (control_q.ControlOutputQ without the counters). */
typedef struct {
    int64_t t_us;
    int32_t tau_u;     /* [N] Q8.23 saturated command */
    int32_t tau_w;     /* [N] Q8.23 */
    int32_t tau_r;     /* [N m] Q3.28 */
    int32_t tau_u_cmd; /* [N] Q8.23 before the actuator bound */
    int32_t tau_w_cmd; /* [N] Q8.23 */
    int32_t tau_r_cmd; /* [N m] Q3.28 */
    int32_t x_e;       /* [m] Q8.23 */
    int32_t y_e;       /* [m] Q8.23 */
    int32_t z_e;       /* [m] Q8.23 */
    int32_t theta_e;   /* [rad] Q9.22 */
    int32_t x_bar;     /* [m] Q8.23 */
    int32_t u_d;       /* [m/s] Q5.26 */
    int32_t r_d;       /* [rad/s] Q5.26 */
    int32_t w_d;       /* [m/s] Q5.26 */
    int32_t u_d_dot;   /* [m/s^2] Q10.21 */
    int32_t r_d_dot;   /* [rad/s^2] Q10.21 */
    int32_t w_d_dot;   /* [m/s^2] Q10.21 */
    int32_t td_u_v1;   /* [m/s] Q5.26 */
    int32_t td_r_v1;   /* [rad/s] Q5.26 */
    int32_t z1u;       /* [m] Q8.23, modular */
    int32_t z2u;       /* [m/s] Q5.26 */
    int32_t z3u;       /* [m/s^2] Q10.21 */
    int32_t z1r;       /* [rad] Q9.22 */
    int32_t z2r;       /* [rad/s] Q5.26 */
    int32_t z3r;       /* [rad/s^2] Q10.21 */
    int32_t z1w;       /* [m] Q8.23 */
    int32_t z2w;       /* [m/s] Q5.26 */
    int32_t z3w;       /* [m/s^2] Q10.21 */
    int32_t theta;     /* [rad] Q9.22 continuous yaw */
    int32_t s;         /* [m] Q8.23 arc length, modular */
} tasr_control_out_t;

/* Compute tick k's command from the measurement and reference (the LESO not updated). */
void tasr_control_step(const tasr_law_params_t *p, tasr_control_state_t *s,
                       const tasr_meas_q_t *m, const tasr_ref_q_t *ref, tasr_control_out_t *out);

/* Eq. 44 for the three channels with this tick's measurements and the applied tau
 * (tau_u, tau_w in Q8.23, tau_r in Q3.28: the saturated command, or the achieved tau
 * after allocation); gaps: the ticks each channel (surge, yaw, heave) missed before this
 * sample (tasr_meas_q_t.gaps). The baseline BSC has no observer. */
void tasr_observer_step(const tasr_law_params_t *p, tasr_control_state_t *s, int32_t tau_u,
                        int32_t tau_w, int32_t tau_r, const int32_t gaps[3]);

/* One whole tick with ideal actuators: control step, then the LESO with the saturated tau. */
void tasr_law_tick(const tasr_law_params_t *p, tasr_control_state_t *s, const tasr_meas_q_t *m,
                   const tasr_ref_q_t *ref, tasr_control_out_t *out);

#endif /* TASR_CONTROL_H */
