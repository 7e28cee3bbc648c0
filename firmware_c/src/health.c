/* Health checks (health.h; firmware_py/stm32/health.py is the specification). */
#include "tasr/health.h"

#include <stddef.h>

const char *const tasr_check_names[TASR_N_CHECKS] = {
    "nan",       "range",  "rate",     "innovation", "stuck",   "future",
    "cross_check", "stale", "heartbeat", "overrun",   "watchdog", "reset",
    "lost",      "cleared", "auth",    "replay",     "counter", "filter",
};

const char *const tasr_subject_names[TASR_N_SUBJECTS] = {
    "fix", "yaw", "depth", "reference", "act", "imu", "depth_node", "jetson", "stm32",
    "velocity", "dvl_node",
};

/* a limit this large (2^31 raw) admits every distance of in-range values: its square is
 * kept below int64 overflow */
#define LIMIT_CAP ((int64_t)1 << 31)

int64_t tasr_wrap_raw(int64_t d, int64_t modulus)
{
    if (modulus == 0) {
        return d;
    }
    int64_t half = modulus >> 1;
    int64_t r = (d + half) % modulus; /* Python's % floors: bring C's remainder to [0, m) */
    if (r < 0) {
        r += modulus;
    }
    return r - half;
}

static int64_t dist2(const int64_t *a, const int64_t *b, int dim, int64_t modulus)
{
    int64_t total = 0;
    for (int i = 0; i < dim; i++) {
        int64_t d = tasr_wrap_raw(a[i] - b[i], modulus);
        total += d * d;
    }
    return total;
}

tasr_check_t tasr_judge_sample(const tasr_sample_limits_t *p, const tasr_sample_state_t *s,
                               const int64_t *value, int dim, int64_t t_us, int64_t now_us,
                               const int64_t *predicted)
{
    if (value == NULL) {
        return TASR_CHECK_NAN;
    }
    if (t_us > now_us + p->future_us) {
        return TASR_CHECK_FUTURE;
    }
    for (int i = 0; i < dim; i++) {
        if (value[i] < p->raw_min || value[i] > p->raw_max) {
            return TASR_CHECK_RANGE;
        }
    }
    if (s->has_last) {
        int64_t dt_us = t_us > s->last_us ? t_us - s->last_us : 0;
        int64_t limit = p->rate_per_s * dt_us / 1000000 + p->noise;
        if (limit > LIMIT_CAP) {
            limit = LIMIT_CAP;
        }
        if (dist2(value, s->last, dim, p->modulus) > limit * limit) {
            return TASR_CHECK_RATE;
        }
    }
    if (predicted != NULL && dist2(value, predicted, dim, p->modulus) > p->gate * p->gate) {
        return TASR_CHECK_INNOVATION;
    }
    return TASR_CHECK_NONE;
}

tasr_check_t tasr_sample_step(const tasr_sample_limits_t *p, tasr_sample_state_t *s,
                              const int64_t *value, int dim, int64_t t_us, int64_t now_us,
                              const int64_t *predicted)
{
    tasr_check_t verdict = tasr_judge_sample(p, s, value, dim, t_us, now_us, predicted);
    if (verdict == TASR_CHECK_NONE) {
        s->has_last = 1;
        s->dim = dim;
        for (int i = 0; i < dim; i++) {
            s->last[i] = value[i];
        }
        s->last_us = t_us;
        s->refused_run = 0;
        s->accepted_run++;
        return verdict;
    }
    tasr_refused_step(s);
    return verdict;
}

void tasr_refused_step(tasr_sample_state_t *s)
{
    s->refused_run++;
    s->accepted_run = 0;
    s->refused++;
}

void tasr_missed_step(tasr_sample_state_t *s)
{
    s->accepted_run = 0;
}

int tasr_stuck_step(const tasr_stuck_limits_t *p, tasr_stuck_state_t *s, const int64_t *value,
                    int dim, int64_t expected)
{
    int same = s->has_previous && s->dim == dim;
    for (int i = 0; same && i < dim; i++) {
        same = value[i] == s->previous[i];
    }
    if (same) {
        int64_t moved = s->expected + (expected >= 0 ? expected : -expected);
        s->repeats++;
        s->expected = moved < INT32_MAX ? moved : INT32_MAX;
    } else {
        s->repeats = 0;
        s->expected = 0;
    }
    s->has_previous = 1;
    s->dim = dim;
    for (int i = 0; i < dim; i++) {
        s->previous[i] = value[i];
    }
    return s->repeats >= p->repeats && s->expected >= p->expected;
}

int tasr_agree_step(const tasr_agree_limits_t *p, tasr_agree_state_t *s, int64_t a, int64_t b)
{
    int64_t d = a - b;
    if (-p->tolerance <= d && d <= p->tolerance) {
        s->run = 0;
        return 0;
    }
    s->run++;
    return s->run >= p->samples;
}

void tasr_heartbeat_received(tasr_heartbeat_state_t *s, int64_t t_us, int32_t node_state,
                             int32_t flags)
{
    s->safe_run = node_state == TASR_NODE_SAFE ? s->safe_run + 1 : 0;
    s->has_last = 1;
    s->last_us = t_us;
    s->node_state = node_state;
    s->fault_flags = flags;
}

int tasr_heartbeat_silent(const tasr_heartbeat_state_t *s, int64_t now_us, int64_t timeout_us,
                          int64_t since_us)
{
    int64_t last = s->has_last ? s->last_us : since_us;
    return now_us - last > timeout_us;
}

int tasr_heartbeat_faulty(const tasr_heartbeat_state_t *s, int64_t safe_heartbeats)
{
    if (!s->has_last) {
        return 0;
    }
    if (s->node_state == TASR_NODE_FAULT || (s->fault_flags & TASR_FAULT_FLAG_SENSOR)) {
        return 1;
    }
    return 0 < safe_heartbeats && safe_heartbeats <= s->safe_run;
}

void tasr_tick_start_step(const tasr_timing_limits_t *p, tasr_timing_state_t *s, int64_t now_us,
                          int *missed, int *expired)
{
    *missed = s->has_start && now_us - s->last_start_us > p->gap_us;
    *expired = s->has_kick && now_us - s->last_kick_us > p->watchdog_us;
    s->has_start = 1;
    s->last_start_us = now_us;
}

int tasr_tick_end_step(const tasr_timing_limits_t *p, tasr_timing_state_t *s, int64_t start_us,
                       int64_t end_us)
{
    s->has_kick = 1;
    s->last_kick_us = end_us;
    return end_us - start_us > p->budget_us;
}
