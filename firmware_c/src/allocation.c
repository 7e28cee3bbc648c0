/* Thrust allocation in fixed point (see allocation.h; allocation.allocate_q is the
 * specification, line by line). Forces are Q8.23 in int64 locals: every magnitude here is
 * below 2^27 (4 Fm = 3.8 N), so no sum or product below can overflow. */
#include "tasr/allocation.h"

#include "tasr/qmath.h"

#define F TASR_ALLOC_FORCE_FRAC

/* atan(x) ~ x sum c_k x^(2k), k = 0..8, |x| <= 1: near-minimax fit of degree 17, the
 * coefficients in Q1.30 (error <= 31 q31 LSB = 1.4e-8 rad). */
static const int32_t atan_coeffs_q30[9] = {
    1073741702, -357906040, 214597112, -152055558, 112733507,
    -77687725,  42719512,   -15466279, 2638631,
};

static int64_t abs64(int64_t x)
{
    return x < 0 ? -x : x;
}

static int64_t min64(int64_t a, int64_t b)
{
    return a < b ? a : b;
}

static int64_t max64(int64_t a, int64_t b)
{
    return a > b ? a : b;
}

int32_t tasr_atan_q31(int32_t x_q31)
{
    int64_t ax = abs64(x_q31);                 /* |INT32_MIN| = 2^31 = 1.0: still fine */
    int64_t z = (ax * ax + ((int64_t)1 << 30)) >> 31; /* x^2 in Q0.31 */
    int64_t acc = atan_coeffs_q30[8];
    for (int k = 7; k >= 0; k--) { /* Horner: acc = c_k + acc z */
        acc = atan_coeffs_q30[k] + ((acc * z + ((int64_t)1 << 30)) >> 31);
    }
    int64_t y = (acc * ax + ((int64_t)1 << 29)) >> 30; /* Q1.30 x Q0.31 -> Q0.31 */
    return (int32_t)(x_q31 < 0 ? -y : y);
}

/* x / 2 rounded half away from zero, so that |half(x)| = half(|x|). */
static int64_t half_q(int64_t x)
{
    return x >= 0 ? (x + 1) >> 1 : -((1 - x) >> 1);
}

/* P(|a|) in Q8.23: the most heave a pair gives with horizontal difference a. */
static int64_t pair_cap(const tasr_alloc_params_t *q, int64_t a)
{
    a = abs64(a);
    int64_t hc2 = (int64_t)q->hc * 2;
    if (a >= (int64_t)q->fm * 2) {
        return 0;
    }
    if (a >= hc2) { /* both jets on the thrust circle: sqrt(4 Fm^2 - a^2) */
        uint64_t n = (uint64_t)(q->fm4_sq - a * a); /* Q17.46, > 0 */
        uint64_t r = q_isqrt_u64(n);
        return (int64_t)(n - r * r > r ? r + 1 : r); /* rounded to nearest, Q8.23 */
    }
    return q_mul(q->t_q30, (int32_t)(a > hc2 - a ? a : hc2 - a), 30); /* at the tilt limit */
}

/* H(s, mu) = P(|mu - s| / 2) + P((mu + s) / 2): heave capacity at |tau_u| = s, |m| = mu. */
static int64_t capacity(const tasr_alloc_params_t *q, int64_t s, int64_t mu)
{
    return pair_cap(q, half_q(mu - s)) + pair_cap(q, half_q(mu + s));
}

/* Stage 3 of the priority: the surge kept and the heave achieved when H(s1, mu) < v.
 * Breakpoints where a pair difference crosses 0, hc or 2 hc on [0, s1], descending. */
static void surge_for_heave(const tasr_alloc_params_t *q, int64_t s1, int64_t mu, int64_t v,
                            int64_t *s_out, int64_t *v_out)
{
    int64_t hc2 = (int64_t)q->hc * 2;
    int64_t hc4 = (int64_t)q->hc * 4;
    const int64_t cands[7] = {mu, mu + hc2, mu - hc2, mu + hc4, mu - hc4, hc2 - mu, hc4 - mu};
    int64_t bs[9];
    int n = 0;
    bs[n++] = s1;
    bs[n++] = 0;
    for (int i = 0; i < 7; i++) {
        if (cands[i] > 0 && cands[i] < s1) {
            bs[n++] = cands[i];
        }
    }
    /* insertion sort, descending, then drop repeats */
    for (int i = 1; i < n; i++) {
        int64_t key = bs[i];
        int j = i - 1;
        while (j >= 0 && bs[j] < key) {
            bs[j + 1] = bs[j];
            j--;
        }
        bs[j + 1] = key;
    }
    int m = 0;
    for (int i = 0; i < n; i++) {
        if (m == 0 || bs[i] != bs[m - 1]) {
            bs[m++] = bs[i];
        }
    }
    n = m;
    int64_t hs[9];
    int64_t hmax = 0;
    for (int i = 0; i < n; i++) {
        hs[i] = capacity(q, bs[i], mu);
        hmax = i == 0 ? hs[i] : max64(hmax, hs[i]);
    }
    int64_t target = min64(v, hmax) - q->heave_slack;
    if (hs[0] >= target) { /* within the slack at the commanded surge: surge is kept */
        *s_out = s1;
        *v_out = hs[0];
        return;
    }
    if (target >= hmax - TASR_ALLOC_TIE_LSB) { /* the largest surge reaching the best */
        int k = 0;
        while (hs[k] < hmax - TASR_ALLOC_TIE_LSB) {
            k++;
        }
        *s_out = bs[k];
        *v_out = hs[k];
        return;
    }
    int k = 1; /* exists: the maximum is not at index 0 and reaches target + 3 */
    while (hs[k] < target - TASR_ALLOC_TIE_LSB) {
        k++;
    }
    int64_t lo = bs[k];
    int64_t hi = bs[k - 1];
    int64_t mid = (lo + hi) >> 1;
    if (abs64(mu - mid) < hc4 && mu + mid < hc4) { /* affine: interpolate, floor toward lo */
        int64_t den = hs[k] - hs[k - 1];
        int64_t num = max64(hs[k] - target, 0) * (hi - lo);
        *s_out = den > 0 ? lo + num / den : lo; /* den <= 0 only with num = 0 */
        *v_out = target;
        return;
    }
    for (int i = 0; i < TASR_ALLOC_BISECT_STEPS && hi - lo > 1; i++) { /* circle-limited */
        mid = (lo + hi) >> 1;
        if (capacity(q, mid, mu) >= target) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    *s_out = lo;
    *v_out = target;
}

/* The jets of one pair: h_a - h_b = a, v_a + v_b = vp, r = tan(gamma) in Q0.31. */
static void pair_jets(const tasr_alloc_params_t *q, int64_t a, int64_t vp, int64_t *h_a,
                      int64_t *h_b, int64_t *v_a, int64_t *v_b, int32_t *r_out)
{
    int64_t half = (abs64(a) + 1) >> 1;
    int64_t n = 0; /* null-space common mode of the pair */
    if (half < q->hc) {
        n = q_mul((int32_t)abs64(vp), q->inv_2t, F);
        n = min64(n, q->hc - half);
    }
    *h_a = half_q(a) + n;
    *h_b = *h_a - a;
    int64_t s = abs64(*h_a) + abs64(*h_b);
    int32_t r = s == 0 ? 0 : q_div64(vp, s, 31, 0);
    r = r > q->t_q31 ? q->t_q31 : r < -q->t_q31 ? -q->t_q31 : r;
    *v_a = q_mul(r, (int32_t)abs64(*h_a), 31);
    *v_b = q_mul(r, (int32_t)abs64(*h_b), 31);
    *r_out = r;
}

/* (F in Q8.23, gamma in Q9.22) of a jet with horizontal part h and tilt tangent r. */
static void jet(const tasr_alloc_params_t *q, int64_t h, int32_t r, int32_t *f_out,
                int32_t *g_out)
{
    if (h == 0) {
        *f_out = 0;
        *g_out = 0;
        return;
    }
    int64_t rr = ((int64_t)r * r + ((int64_t)1 << 30)) >> 31; /* r^2 in Q0.31 */
    uint64_t n = (uint64_t)(((int64_t)1 << 31) + rr) << 29;  /* 1 + r^2 in Q2.60 */
    uint64_t sq = q_isqrt_u64(n);
    if (n - sq * sq > sq) {
        sq += 1; /* sqrt(1 + r^2) in Q1.30, rounded */
    }
    int32_t f = q_mul((int32_t)abs64(h), (int32_t)sq, 30);
    f = f < q->fm ? f : q->fm; /* rounding may pass Fm by an LSB */
    int64_t g = q_rshift_round(tasr_atan_q31(r), 31 - TASR_ALLOC_GAMMA_FRAC);
    g = min64(g, q->gamma_max);
    g = max64(g, -(int64_t)q->gamma_max);
    /* gamma = atan(v / h): v = r |h| flips with the sign of h */
    *f_out = h > 0 ? f : -f;
    *g_out = (int32_t)(h > 0 ? g : -g);
}

/* The allocation (allocation._allocate_q): with a branch state, the reversal hold applies.
 * Sets *upper (the result is on the upper branch, |u| + |m| > 2 hc) and *contested (the
 * surge command reached beyond the lower branch while heave was short there). */
static void allocate_core(const tasr_alloc_params_t *q, const tasr_branch_state_t *state,
                          int32_t tau_u_q, int32_t tau_w_q, int32_t tau_r_q, uint32_t *sat,
                          tasr_allocation_t *out, int *upper, int *contested)
{
    int ff = q->force_frac_bits;
    int mf = q->moment_frac_bits;
    int64_t u_cmd = q_rescale(tau_u_q, ff, F);
    int64_t w_cmd = q_rescale(tau_w_q, ff, F);
    int64_t m_cmd = q_mul(tau_r_q, q->inv_l, mf); /* m = tau_r / l, Q8.23 */
    int64_t fm4 = (int64_t)q->fm * 4;
    int64_t m = min64(max64(m_cmd, -fm4), fm4); /* stage 1: yaw */
    int64_t s_max = fm4 - abs64(m);
    int64_t u1 = min64(max64(u_cmd, -s_max), s_max); /* stage 2: horizontal budget */
    int64_t v_cmd = q_neg((int32_t)w_cmd);
    int64_t mu = abs64(m);
    int64_t s1 = abs64(u1);
    int64_t v_abs = abs64(v_cmd);
    int64_t hc2 = (int64_t)q->hc * 2;
    int64_t s_lower = max64(0, hc2 - mu); /* the lower branch ends at |tau_u| = 2 hc - |m| */
    int64_t cap1 = capacity(q, s1, mu);
    int64_t s;
    int64_t v_ok;
    if (v_abs <= cap1 + TASR_ALLOC_TIE_LSB) { /* a rounding shortfall is a tie */
        s = s1;
        v_ok = v_abs;
    } else if (q->heave_over_surge) { /* stage 3: heave before surge */
        surge_for_heave(q, s1, mu, v_abs, &s, &v_ok);
    } else { /* stage 3, the alternative: surge kept, heave clamped to what is left */
        s = s1;
        v_ok = cap1;
    }
    /* the reversal hold: surge would go to the upper branch (two jets reverse) while heave
     * asks more than the lower branch's end gives */
    int64_t h_lower = capacity(q, s_lower, mu);
    *contested = q->heave_over_surge && 0 < s_lower && s_lower < s &&
                 v_abs > h_lower + TASR_ALLOC_TIE_LSB;
    if (*contested && state != 0 && !state->upper &&
        state->held_ticks < q->reversal_hold_ticks) {
        int64_t s_low;
        int64_t v_low;
        if (v_abs <= h_lower) {
            s_low = s_lower;
            v_low = v_abs;
        } else {
            surge_for_heave(q, s_lower, mu, v_abs, &s_low, &v_low);
        }
        if (v_low >= v_ok - TASR_ALLOC_HOLD_TIE_LSB) { /* held only where it costs no heave */
            s = s_low;
            v_ok = v_low;
        }
    }
    int sat_heave = v_ok < v_abs;
    int64_t u = u1 >= 0 ? s : -s;
    int64_t v = v_cmd >= 0 ? v_ok : -v_ok;
    int64_t a12 = half_q(m - u); /* h1 - h2 */
    int64_t a34 = half_q(m + u); /* h3 - h4 */
    int64_t cap12 = pair_cap(q, a12);
    int64_t cap34 = pair_cap(q, a34);
    int64_t cap = cap12 + cap34;
    int64_t v12 = cap == 0 ? 0 : q_div64(v * cap12, cap, 0, 0); /* share ~ capacity */
    int64_t h[4];
    int64_t vv[4];
    int32_t r12;
    int32_t r34;
    pair_jets(q, a12, v12, &h[0], &h[1], &vv[0], &vv[1], &r12);
    pair_jets(q, a34, v - v12, &h[2], &h[3], &vv[2], &vv[3], &r34);
    jet(q, h[0], r12, &out->F_q[0], &out->gamma_q[0]);
    jet(q, h[1], r12, &out->F_q[1], &out->gamma_q[1]);
    jet(q, h[2], r34, &out->F_q[2], &out->gamma_q[2]);
    jet(q, h[3], r34, &out->F_q[3], &out->gamma_q[3]);
    int64_t u_a = -h[0] + h[1] + h[2] - h[3]; /* Eq. 2 from the jets' components, exact */
    int64_t v_a = vv[0] + vv[1] + vv[2] + vv[3];
    int64_t m_a = h[0] - h[1] + h[2] - h[3];
    out->tau_u_q = q_rescale((int32_t)u_a, F, ff);
    out->tau_w_q = q_rescale(q_sat32(-v_a), F, ff);
    out->tau_r_q = q_mul((int32_t)m_a, q->l_q31, F + 31 - mf); /* tau_r = l m */
    out->sat_surge = u != u_cmd;
    out->sat_heave = sat_heave;
    out->sat_yaw = m != m_cmd;
    if (sat != 0) {
        if (out->sat_surge) {
            q_count(&sat[TASR_ALLOC_SAT_SURGE]);
        }
        if (out->sat_heave) {
            q_count(&sat[TASR_ALLOC_SAT_HEAVE]);
        }
        if (out->sat_yaw) {
            q_count(&sat[TASR_ALLOC_SAT_YAW]);
        }
    }
    *upper = abs64(u) + mu > hc2;
}

void tasr_allocate(const tasr_alloc_params_t *q, int32_t tau_u_q, int32_t tau_w_q,
                   int32_t tau_r_q, uint32_t *sat, tasr_allocation_t *out)
{
    int upper;
    int contested;
    allocate_core(q, 0, tau_u_q, tau_w_q, tau_r_q, sat, out, &upper, &contested);
}

void tasr_allocate_step(const tasr_alloc_params_t *q, tasr_branch_state_t *state,
                        int32_t tau_u_q, int32_t tau_w_q, int32_t tau_r_q, uint32_t *sat,
                        tasr_allocation_t *out)
{
    int upper;
    int contested;
    allocate_core(q, state, tau_u_q, tau_w_q, tau_r_q, sat, out, &upper, &contested);
    /* allocation.next_branch: the count saturates at the hold (no wrap) and restarts on a
     * tick that is not contested, on the upper branch, or after one there */
    if (upper || state->upper || !contested) {
        state->held_ticks = 0;
    } else {
        int64_t held = (int64_t)state->held_ticks + 1;
        state->held_ticks = (int32_t)min64(held, q->reversal_hold_ticks);
    }
    state->upper = upper;
}
