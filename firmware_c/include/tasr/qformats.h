/* Q formats of every signal of the fixed-point control law, and its saturation counters.
 *
 * The C twin of firmware_py/stm32/qformats.py. A value in Qm.f is an int32_t with f
 * fraction bits and m = 31 - f integer bits: value = raw / 2^f.
 *
 *     Q8.23  positions, body errors, x_bar, arc length, tau_u, tau_w   +-256 m | N
 *     bit:   31  30              23  22                                      0
 *           +---+------------------+------------------------------------------+
 *           | s | 8 integer bits   | 23 fraction bits                         |
 *           +---+------------------+------------------------------------------+
 *
 *     Q9.22  angles: IMU yaw, continuous yaw theta, theta_ref, theta_e, z1r  +-512 rad
 *     Q5.26  speeds and rates: u, r, w, u_d, r_d, w_d, z2, TD v1   +-32 m/s | rad/s
 *     Q10.21 accelerations: u_d_dot, r_d_dot, w_d_dot, z3, TD v2   +-1024 /s^2
 *     Q3.28  LESO innovations e = z1 - y; tau_r                     +-8 m | rad | N m
 *     Q0.31  sin, cos, tanh                                         [-1, 1)
 *     Q1.30  1 - tanh^2(r_d)                                        [0, 1]
 *
 * The arc length s (Eq. 45) and the surge LESO's z1u are MODULAR Q8.23: they wrap modulo
 * 2^32 LSB = 512 m; only differences of s are meaningful.
 */
#ifndef TASR_QFORMATS_H
#define TASR_QFORMATS_H

#define TASR_POS_FRAC 23        /* Q8.23 [m] positions, x_e y_e z_e, x_bar, s, z1u, z1w */
#define TASR_ANGLE_FRAC 22      /* Q9.22 [rad] yaw, theta, theta_ref, theta_e, z1r */
#define TASR_VEL_FRAC 26        /* Q5.26 [m/s | rad/s] velocities, u_d r_d w_d, z2, TD v1 */
#define TASR_DOT_FRAC 21        /* Q10.21 [m/s^2 | rad/s^2] derivatives, z3, TD v2, fhan */
#define TASR_INNOV_FRAC 28      /* Q3.28 [m | rad] LESO innovation e = z1 - y */
#define TASR_FORCE_FRAC 23      /* Q8.23 [N] tau_u, tau_w */
#define TASR_MOMENT_FRAC 28     /* Q3.28 [N m] tau_r */
#define TASR_TRIG_FRAC 31       /* Q0.31 [-] sin, cos, tanh */
#define TASR_ONE_MINUS_FRAC 30  /* Q1.30 [-] 1 - tanh^2(r_d), which reaches 1.0 exactly */
#define TASR_MID_ANGLE_FRAC (TASR_ANGLE_FRAC + 1)  /* 2 theta_bar in Q9.22 read as theta_bar */
#define TASR_HALF_ANGLE_FRAC (TASR_ANGLE_FRAC + 1) /* theta_e read with 23 bits is theta_e/2 */
#define TASR_ONE_Q30 ((int32_t)1 << TASR_ONE_MINUS_FRAC) /* 1.0 in Q1.30 */

/* Index of each sticky saturation counter (uint32_t sat[TASR_N_SAT]); the same indices
 * and names as qformats.Sat. A counter increments when its signal, or an intermediate of
 * the equation computing it, is clamped to its int32 format (TAU_*: the actuator bound). */
enum tasr_sat {
    TASR_SAT_INPUT = 0,      /* a measurement or reference outside its format at the edge */
    TASR_SAT_THETA = 1,      /* continuous yaw at +-512 rad */
    TASR_SAT_ARC = 2,        /* Eq. 45: position step or arc increment outside Q8.23 */
    TASR_SAT_X_E = 3,        /* Eq. 15: x_e, or x_r - x, y_r - y */
    TASR_SAT_Y_E = 4,        /* Eq. 15: y_e */
    TASR_SAT_Z_E = 5,        /* z_e = z_r - z */
    TASR_SAT_R_D = 6,        /* Eq. 24b: r_d and its product cos(theta_e/2) u_ref y_e */
    TASR_SAT_X_BAR = 7,      /* Eq. 17: x_bar */
    TASR_SAT_U_D = 8,        /* Eq. 24a: u_d and its products */
    TASR_SAT_W_D = 9,        /* Eq. 24c: w_d */
    TASR_SAT_U_D_DOT = 10,   /* u_d_dot (backward difference) */
    TASR_SAT_R_D_DOT = 11,   /* r_d_dot (Eq. 26 or backward difference) */
    TASR_SAT_W_D_DOT = 12,   /* w_d_dot = w_ref_dot + k5 (w_ref - w) */
    TASR_SAT_TD_U_V1 = 13,   /* TD of u_d: v1, v2, fhan arguments */
    TASR_SAT_TD_U_V2 = 14,
    TASR_SAT_TD_U_FH = 15,
    TASR_SAT_TD_R_V1 = 16,   /* TD of r_d */
    TASR_SAT_TD_R_V2 = 17,
    TASR_SAT_TD_R_FH = 18,
    TASR_SAT_LESO_U_E = 19,  /* surge LESO: innovation, z1 (modular: never), z2, z3 */
    TASR_SAT_LESO_U_Z1 = 20,
    TASR_SAT_LESO_U_Z2 = 21,
    TASR_SAT_LESO_U_Z3 = 22,
    TASR_SAT_LESO_R_E = 23,  /* yaw LESO: innovation (wrapped: never), z1, z2, z3 */
    TASR_SAT_LESO_R_Z1 = 24,
    TASR_SAT_LESO_R_Z2 = 25,
    TASR_SAT_LESO_R_Z3 = 26,
    TASR_SAT_LESO_W_E = 27,  /* heave LESO */
    TASR_SAT_LESO_W_Z1 = 28,
    TASR_SAT_LESO_W_Z2 = 29,
    TASR_SAT_LESO_W_Z3 = 30,
    TASR_SAT_TAU_U_CMD = 31, /* Eq. 46a/34a: tau_u before the bound, outside Q8.23 */
    TASR_SAT_TAU_W_CMD = 32, /* Eq. 46c/34c */
    TASR_SAT_TAU_R_CMD = 33, /* Eq. 46b/34b, outside Q3.28 */
    TASR_SAT_TAU_U = 34,     /* tau_u clamped to +-4 N */
    TASR_SAT_TAU_W = 35,     /* tau_w clamped to +-4 N */
    TASR_SAT_TAU_R = 36,     /* tau_r clamped to +-0.5 N m */
    TASR_N_SAT = 37
};

#endif /* TASR_QFORMATS_H */
