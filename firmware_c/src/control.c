/* The control tick in fixed point (see control.h; control_q.py is the specification). */
#include "tasr/control.h"

#include "tasr/qmath.h"

#define SH_POS_TRIG TASR_TRIG_FRAC                                  /* Q23 x Q31 -> Q23 */
#define SH_VEL_POS_TO_VEL TASR_POS_FRAC                             /* Q26 x Q23 -> Q26 */
#define SH_DOT_POS_TO_VEL (TASR_DOT_FRAC + TASR_POS_FRAC - TASR_VEL_FRAC) /* Q44 -> Q26 */
#define SH_DOT_POS_TO_DOT TASR_POS_FRAC                             /* Q21 x Q23 -> Q21 */
#define SH_VEL_TRIG_TO_49 (TASR_TRIG_FRAC - TASR_POS_FRAC)          /* Q57 -> Q49: 8 */
#define SH_VEL_VEL_TO_DOT (2 * TASR_VEL_FRAC - TASR_DOT_FRAC)       /* Q52 -> Q21: 31 */
#define SH_TH2_TO_Q30 (2 * TASR_TRIG_FRAC - TASR_ONE_MINUS_FRAC)    /* Q62 -> Q30: 32 */

/* An exact int64 value (a difference of two int32) -> int32 with a counted clamp. */
static int32_t sat_count(int64_t x, uint32_t *counter)
{
    return q_sat_clamp(x, INT32_MIN, INT32_MAX, counter);
}

/* Continuous yaw (Q9.22) and modular arc length (Q8.23) after this measurement (Eq. 45). */
static void measure(const tasr_control_state_t *s, const tasr_meas_q_t *m, uint32_t *sat,
                    int32_t *theta_out, int32_t *arc_out)
{
    if (!s->started) {
        *theta_out = m->yaw;
        *arc_out = 0;
        return;
    }
    int32_t d = q_wrap_pi((int64_t)m->yaw - s->yaw_raw_prev, TASR_ANGLE_FRAC); /* < pi */
    *theta_out = sat_count((int64_t)s->theta + d, &sat[TASR_SAT_THETA]);
    /* theta_bar = yaw_prev + d/2 = (theta + theta_prev)/2 mod 2 pi: 2 theta_bar in Q9.22
     * is theta_bar in Q8.23, wrapped */
    int32_t sm;
    int32_t cm;
    int32_t mid = q_wrap_pi((int64_t)s->yaw_raw_prev * 2 + d, TASR_MID_ANGLE_FRAC);
    q_sin_cos_rad(mid, TASR_MID_ANGLE_FRAC, &sm, &cm);
    int32_t dx = sat_count((int64_t)m->x - s->x_prev, &sat[TASR_SAT_ARC]);
    int32_t dy = sat_count((int64_t)m->y - s->y_prev, &sat[TASR_SAT_ARC]);
    int32_t ds = q_sat_round(q_mac(q_mac(0, cm, dx), sm, dy), SH_POS_TRIG, &sat[TASR_SAT_ARC]);
    *arc_out = q_wrap32((int64_t)s->s + ds); /* modulo 2^32 LSB = 512 m by design */
}

/* Backward difference (now - prev) / T: Q26 -> Q21 with the constant 1/T. */
static int32_t backward_diff(const tasr_law_params_t *p, int32_t now, int32_t prev,
                             uint32_t *counter)
{
    const tasr_lin_t *L = &p->diff;
    return q_sat_round(q_mac(q_mac(0, L->c[0], now), -L->c[0], prev), L->g, counter);
}

/* v|v| for a Q5.26 velocity, in Q10.21 (|v| < 32, so v^2 < 1024: never clamps). */
static int32_t abs_sq(int32_t v)
{
    int64_t av = v < 0 ? -(int64_t)v : v; /* 2^31 for INT32_MIN */
    return q_sat32(q_rshift_round((int64_t)v * av, SH_VEL_VEL_TO_DOT));
}

/* Eq. 46 (or 34) of one channel, the reciprocals of a3, b3, c3 folded into L->c. x in
 * order: position-like error (x_bar, sin(theta_e/2) or z_e), derivative of the desired
 * velocity, desired velocity, velocity (z2 or the true one), disturbance term (z3, or v|v|
 * for the baseline's quadratic damping). */
static int32_t tau_channel(const tasr_lin_t *L, int32_t x0, int32_t x1, int32_t x2, int32_t x3,
                           int32_t x4, uint32_t *counter)
{
    int64_t acc = q_mac(q_mac(0, L->c[0], x0), L->c[1], x1);
    acc = q_mac(q_mac(q_mac(acc, L->c[2], x2), L->c[3], x3), L->c[4], x4);
    return q_sat_round(acc, L->g, counter);
}

/* Eq. 26 with Eqs. 27-28 (LESO-BSC, no TD): the analytic r_d_dot assuming r = r_d;
 * theta_e_dot = r_ref - r_d (Eq. 28). */
static int32_t r_d_dot_eq26(const tasr_law_params_t *p, const tasr_ref_q_t *ref, uint32_t *sat,
                            int32_t y_e, int32_t r_d, int32_t y_e_dot, int32_t s_h, int32_t c_h)
{
    uint32_t *cnt = &sat[TASR_SAT_R_D_DOT];
    int32_t theta_e_dot = sat_count((int64_t)ref->r - r_d, cnt); /* Q26 */
    int32_t t0 = q_mul(q_mul(c_h, y_e_dot, TASR_TRIG_FRAC), ref->u, SH_VEL_VEL_TO_DOT);
    int32_t t1 = q_sat_round(q_mac(0, q_mul(c_h, y_e, TASR_TRIG_FRAC), ref->u_dot),
                             SH_DOT_POS_TO_DOT, cnt);
    int32_t t2 = q_mul(q_mul(s_h, ref->u, TASR_TRIG_FRAC), theta_e_dot, SH_VEL_VEL_TO_DOT);
    t2 = q_sat_round(q_mac(0, t2, y_e), SH_DOT_POS_TO_DOT, cnt);
    int32_t t3 = q_mul(c_h, theta_e_dot, TASR_TRIG_FRAC); /* Q26 */
    const tasr_lin_t *L = &p->r_d_dot;
    int64_t acc = q_mac(q_lsl(ref->r_dot, L->g), L->c[0], t0);
    acc = q_mac(q_mac(q_mac(acc, L->c[1], t1), L->c[2], t2), L->c[3], t3);
    return q_sat_round(acc, L->g, cnt);
}

void tasr_control_step(const tasr_law_params_t *p, tasr_control_state_t *s,
                       const tasr_meas_q_t *m, const tasr_ref_q_t *ref, tasr_control_out_t *out)
{
    uint32_t *sat = s->sat;
    const int started = s->started != 0;
    const int kind = p->kind;
    int32_t theta;
    int32_t arc;
    measure(s, m, sat, &theta, &arc);
    tasr_leso_state_t lu = s->leso_u;
    tasr_leso_state_t lr = s->leso_r;
    tasr_leso_state_t lw = s->leso_w;
    if (!started) {
        tasr_leso_init(&lu, arc);
        tasr_leso_init(&lr, theta);
        tasr_leso_init(&lw, m->z);
    }

    /* Eq. 15 with the corrected 4x4 T(theta); the IMU yaw = theta (mod 2 pi) carries the
     * trigonometry */
    int32_t st;
    int32_t ct;
    q_sin_cos_rad(m->yaw, TASR_ANGLE_FRAC, &st, &ct);
    int32_t dx = sat_count((int64_t)ref->x - m->x, &sat[TASR_SAT_X_E]);
    int32_t dy = sat_count((int64_t)ref->y - m->y, &sat[TASR_SAT_X_E]);
    int32_t x_e = q_sat_round(q_mac(q_mac(0, ct, dx), st, dy), SH_POS_TRIG, &sat[TASR_SAT_X_E]);
    /* |ct dy - st dx| < 2^63: no int64 overflow */
    int32_t y_e = q_sat_round(q_mac(0, ct, dy) - q_mac(0, st, dx), SH_POS_TRIG,
                              &sat[TASR_SAT_Y_E]);
    int32_t z_e = sat_count((int64_t)ref->z - m->z, &sat[TASR_SAT_Z_E]);
    int32_t theta_e = q_wrap_pi((int64_t)ref->theta - theta, TASR_ANGLE_FRAC); /* (-pi, pi] */
    int32_t s_h;
    int32_t c_h;
    q_sin_cos_rad(theta_e, TASR_HALF_ANGLE_FRAC, &s_h, &c_h); /* of theta_e / 2 */
    int32_t s_e;
    int32_t c_e;
    q_sin_cos_rad(theta_e, TASR_ANGLE_FRAC, &s_e, &c_e);

    /* Eq. 24b: r_d = r_ref + 2 k3 cos(theta_e/2) u_ref y_e + k4 sin(theta_e/2) */
    const tasr_lin_t *L = &p->r_d;
    int32_t cuy = q_sat_round(q_mac(0, q_mul(c_h, ref->u, TASR_TRIG_FRAC), y_e),
                              SH_VEL_POS_TO_VEL, &sat[TASR_SAT_R_D]);
    int64_t acc = q_mac(q_mac(q_lsl(ref->r, L->g), L->c[0], cuy), L->c[1], s_h);
    int32_t r_d = q_sat_round(acc, L->g, &sat[TASR_SAT_R_D]);

    tasr_td_state_t td_r = s->td_r;
    int32_t r_d_dot = 0;
    if (kind == TASR_TDS_LESO_BSC) {
        if (!started) {
            tasr_td_init(&td_r, r_d);
        }
        tasr_td_step(&p->td_r, &td_r, r_d, sat);
        r_d_dot = td_r.v2; /* estimated by the TD (Eq. 37) */
    } else if (kind == TASR_BSC && started) {
        r_d_dot = backward_diff(p, r_d, s->r_d_prev, &sat[TASR_SAT_R_D_DOT]);
    } /* LESO-BSC: Eq. 26 below, once y_e_dot is known */

    int32_t th = q_tanh(r_d, TASR_VEL_FRAC);
    /* Eq. 17: x_bar = x_e - k1 tanh(r_d) y_e */
    L = &p->x_bar;
    int32_t x_bar = q_sat_round(q_mac(q_lsl(x_e, L->g), L->c[0], q_mul(th, y_e, TASR_TRIG_FRAC)),
                                L->g, &sat[TASR_SAT_X_BAR]);

    /* y_e_dot = -r_d x_e + u_ref sin(theta_e) (Eq. 16/27, r = r_d), Q49 -> Q26 */
    acc = q_rshift_round(q_mac(0, ref->u, s_e), SH_VEL_TRIG_TO_49) - q_mac(0, r_d, x_e);
    int32_t y_e_dot = q_sat_round(acc, SH_VEL_POS_TO_VEL, &sat[TASR_SAT_U_D]);
    if (kind == TASR_LESO_BSC) {
        r_d_dot = r_d_dot_eq26(p, ref, sat, y_e, r_d, y_e_dot, s_h, c_h);
    }

    /* Eq. 24a: u_d = u_ref cos(theta_e) - k1 (1 - th^2) r_d_dot y_e - k1 th y_e_dot + k2 x_bar */
    L = &p->u_d;
    int32_t one_m_th2 = TASR_ONE_Q30 - q_mul(th, th, SH_TH2_TO_Q30); /* Q1.30 in [0, 1] */
    int32_t t1 = q_mul(one_m_th2, r_d_dot, TASR_ONE_MINUS_FRAC);    /* Q21, |.| <= |r_d_dot| */
    t1 = q_sat_round(q_mac(0, t1, y_e), SH_DOT_POS_TO_VEL, &sat[TASR_SAT_U_D]);
    acc = q_lsl(q_mul(ref->u, c_e, TASR_TRIG_FRAC), L->g);
    acc = q_mac(q_mac(acc, L->c[0], t1), L->c[1], q_mul(th, y_e_dot, TASR_TRIG_FRAC));
    acc = q_mac(acc, L->c[2], x_bar);
    int32_t u_d = q_sat_round(acc, L->g, &sat[TASR_SAT_U_D]);

    tasr_td_state_t td_u = s->td_u;
    int32_t u_d_dot = 0;
    if (kind == TASR_TDS_LESO_BSC) {
        if (!started) {
            tasr_td_init(&td_u, u_d);
        }
        tasr_td_step(&p->td_u, &td_u, u_d, sat);
        u_d_dot = td_u.v2;
    } else if (started) {
        u_d_dot = backward_diff(p, u_d, s->u_d_prev, &sat[TASR_SAT_U_D_DOT]);
    }

    /* Eq. 24c: w_d = w_ref + k5 z_e */
    L = &p->w_d;
    int32_t w_d = q_sat_round(q_mac(q_lsl(ref->w, L->g), L->c[0], z_e), L->g, &sat[TASR_SAT_W_D]);
    /* w_d_dot = w_ref_dot + k5 (w_ref - w): true w for BSC, the LESO's z2w otherwise */
    int32_t w = kind == TASR_BSC ? m->w : lw.z2;
    L = &p->w_d_dot;
    acc = q_mac(q_mac(q_lsl(ref->w_dot, L->g), L->c[0], ref->w), L->c[1], w);
    int32_t w_d_dot = q_sat_round(acc, L->g, &sat[TASR_SAT_W_D_DOT]);

    int32_t tu;
    int32_t tr;
    int32_t tw;
    if (kind == TASR_BSC) { /* Eq. 34 with true velocities and the nominal model */
        tu = tau_channel(&p->bsc_u, x_bar, u_d_dot, u_d, m->u, abs_sq(m->u),
                         &sat[TASR_SAT_TAU_U_CMD]);
        tr = tau_channel(&p->bsc_r, s_h, r_d_dot, r_d, m->r, abs_sq(m->r),
                         &sat[TASR_SAT_TAU_R_CMD]);
        tw = tau_channel(&p->bsc_w, z_e, w_d_dot, w_d, m->w, abs_sq(m->w),
                         &sat[TASR_SAT_TAU_W_CMD]);
    } else { /* Eq. 46 with the LESO's velocities z2 and disturbances z3 */
        tu = tau_channel(&p->tau_u, x_bar, u_d_dot, u_d, lu.z2, lu.z3, &sat[TASR_SAT_TAU_U_CMD]);
        tr = tau_channel(&p->tau_r, s_h, r_d_dot, r_d, lr.z2, lr.z3, &sat[TASR_SAT_TAU_R_CMD]);
        tw = tau_channel(&p->tau_w, z_e, w_d_dot, w_d, lw.z2, lw.z3, &sat[TASR_SAT_TAU_W_CMD]);
    }

    /* output saturation to the actuator bounds (paper Sec. 4), counted per channel */
    out->t_us = m->t_us;
    out->tau_u = q_sat_clamp(tu, -p->tau_u_max, p->tau_u_max, &sat[TASR_SAT_TAU_U]);
    out->tau_w = q_sat_clamp(tw, -p->tau_w_max, p->tau_w_max, &sat[TASR_SAT_TAU_W]);
    out->tau_r = q_sat_clamp(tr, -p->tau_r_max, p->tau_r_max, &sat[TASR_SAT_TAU_R]);
    out->tau_u_cmd = tu;
    out->tau_w_cmd = tw;
    out->tau_r_cmd = tr;
    out->x_e = x_e;
    out->y_e = y_e;
    out->z_e = z_e;
    out->theta_e = theta_e;
    out->x_bar = x_bar;
    out->u_d = u_d;
    out->r_d = r_d;
    out->w_d = w_d;
    out->u_d_dot = u_d_dot;
    out->r_d_dot = r_d_dot;
    out->w_d_dot = w_d_dot;
    out->td_u_v1 = td_u.v1;
    out->td_r_v1 = td_r.v1;
    out->z1u = lu.z1;
    out->z2u = lu.z2;
    out->z3u = lu.z3;
    out->z1r = lr.z1;
    out->z2r = lr.z2;
    out->z3r = lr.z3;
    out->z1w = lw.z1;
    out->z2w = lw.z2;
    out->z3w = lw.z3;
    out->theta = theta;
    out->s = arc;

    s->started = 1;
    s->yaw_raw_prev = m->yaw;
    s->theta = theta;
    s->s = arc;
    s->x_prev = m->x;
    s->y_prev = m->y;
    s->z = m->z;
    s->leso_u = lu;
    s->leso_r = lr;
    s->leso_w = lw;
    s->td_u = td_u;
    s->td_r = td_r;
    s->u_d_prev = u_d;
    s->r_d_prev = r_d;
}

void tasr_observer_step(const tasr_law_params_t *p, tasr_control_state_t *s, int32_t tau_u,
                        int32_t tau_w, int32_t tau_r, const int32_t gaps[3])
{
    if (p->kind == TASR_BSC) {
        return;
    }
    tasr_leso_step(&p->leso_u, &s->leso_u, s->s, tau_u, gaps[0], s->sat);
    tasr_leso_step(&p->leso_r, &s->leso_r, s->theta, tau_r, gaps[1], s->sat);
    tasr_leso_step(&p->leso_w, &s->leso_w, s->z, tau_w, gaps[2], s->sat);
}

void tasr_law_tick(const tasr_law_params_t *p, tasr_control_state_t *s, const tasr_meas_q_t *m,
                   const tasr_ref_q_t *ref, tasr_control_out_t *out)
{
    tasr_control_step(p, s, m, ref, out);
    tasr_observer_step(p, s, out->tau_u, out->tau_w, out->tau_r, m->gaps);
}
