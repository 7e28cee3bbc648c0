/* The STM32 firmware application (app.h; firmware_py/stm32/app.py is the specification:
 * each function below ports the method it is named after, statement for statement, and
 * reads the clock exactly where app.py does, since a stretched clock (an overrun fault)
 * makes every read after the tick's first one later). */
#include "tasr/app.h"

#include <math.h>
#include <string.h>

#include "tasr/edge.h"
#include "tasr/qmath.h"

#include <float.h>

#define PI 3.141592653589793 /* math.pi */
#define CONTROL_PERIOD_US 20000 /* [us] one control tick (signals.CONTROL_PERIOD_US) */
#define STORAGE_KEY "signing_time"
#define MODE_TRACKING 1         /* custom_mode: follow the reference stream */
#define FAULT_FLAG_STALE 0x01   /* STM32_HB.FaultFlags bit 0: an input stale */
#define FAULT_FLAG_SATURATED 0x04
#define FAULT_FLAG_FAULT 0x08
#define ACT_FLAG_AUTH_FAILED 0x10 /* ACT_HB FaultFlags bit 4: it refused our commands */
#define UINT16_MAX_COUNT 0xFFFF

/* STM32_HB.State of each firmware state: 0 boot, 1 operational, 2 safe, 3 fault */
static const int node_state_of[5] = {0, 1, 1, 2, 3};
/* the sensor input a node measures (NODE_INPUT), -1: none */
static const int node_input[TASR_N_NODES] = {-1, TASR_IN_YAW, TASR_IN_DEPTH, TASR_IN_VELOCITY,
                                             -1};
static const int node_subject[TASR_N_NODES] = {TASR_SUBJECT_ACT, TASR_SUBJECT_IMU,
                                               TASR_SUBJECT_DEPTH_NODE, TASR_SUBJECT_DVL_NODE,
                                               TASR_SUBJECT_JETSON};
static const int input_subject[TASR_N_AGED] = {TASR_SUBJECT_REFERENCE, TASR_SUBJECT_FIX,
                                               TASR_SUBJECT_YAW, TASR_SUBJECT_DEPTH,
                                               TASR_SUBJECT_VELOCITY};

/* what each check does beyond recording it (app.REACTIONS) */
enum { R_RECORD, R_REFUSE, R_LOSE, R_NODE, R_RESET };
static const int reaction[TASR_N_CHECKS] = {
    R_REFUSE, R_REFUSE, R_REFUSE, R_REFUSE, R_LOSE,   R_REFUSE, R_LOSE,   R_RECORD, R_NODE,
    R_RECORD, R_RESET,  R_RECORD, R_LOSE,   R_RECORD, R_RECORD, R_RECORD, R_RECORD, R_RECORD,
};

/* --- Python's float semantics ------------------------------------------------------------- */

/* round() of a float: to nearest, ties to even (rint in the default rounding mode) */
static int64_t py_round(double v)
{
    return (int64_t)rint(v);
}

/* app._mm: a position [m] in whole mm, 0 when it is not finite */
static int mm(const tasr_app_t *app, double v, int64_t *out)
{
    if (!isfinite(v)) {
        return 0;
    }
    *out = py_round(v * app->cfg->mm_per_m);
    return 1;
}

/* app._wrap_pi: math.remainder(angle, 2 pi), -pi taken as pi */
static double wrap_pi(double angle)
{
    double w = remainder(angle, 2.0 * PI);
    return w == -PI ? PI : w;
}

/* math.hypot of two floats: CPython's vector_norm (lossless scaling, exact squares,
 * compensated sum, one differential correction of the root), not libm's hypot */
static double py_hypot(double a, double b)
{
    double v[2] = {fabs(a), fabs(b)};
    double max = 0.0;
    int found_nan = 0;
    for (int i = 0; i < 2; i++) {
        found_nan |= isnan(v[i]);
        if (v[i] > max) {
            max = v[i];
        }
    }
    if (isinf(max)) {
        return max;
    }
    if (found_nan) {
        return NAN;
    }
    if (max == 0.0) {
        return max;
    }
    int max_e;
    frexp(max, &max_e);
    if (max_e < -1023) { /* subnormals: the scale would overflow; normalise first */
        return DBL_MIN * py_hypot(v[0] / DBL_MIN, v[1] / DBL_MIN);
    }
    double scale = ldexp(1.0, -max_e);
    double csum = 1.0;
    double frac1 = 0.0;
    double frac2 = 0.0;
    for (int i = 0; i < 2; i++) {
        double x = v[i] * scale;
        double hi = x * x;
        double lo = fma(x, x, -hi); /* the square's exact error */
        double s = csum + hi;
        double z = s - csum;
        frac2 += hi - z;
        csum = s;
        frac1 += lo;
    }
    double h = sqrt(csum - 1.0 + (frac1 + frac2));
    double hi = -h * h;
    double lo = fma(-h, h, -hi);
    double s = csum + hi;
    double z = s - csum;
    frac2 += hi - z;
    csum = s;
    frac1 += lo;
    double x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h); /* differential correction */
    return h / scale;
}

static int64_t micros(const tasr_hal_t *hal)
{
    return (int64_t)hal->micros(hal->ctx);
}

static int is_armed(int state)
{
    return state == TASR_STATE_ARMED || state == TASR_STATE_TRACKING ||
           state == TASR_STATE_DEGRADED;
}

static int is_control(int state)
{
    return state == TASR_STATE_TRACKING || state == TASR_STATE_DEGRADED;
}

/* --- state -------------------------------------------------------------------------------- */

static void update_state(tasr_app_t *app, int64_t now);

/* app._cold_start: everything RAM holds, as after a power-up or a reset */
static void cold_start(tasr_app_t *app)
{
    const tasr_app_config_t *cfg = app->cfg;
    app->state = TASR_STATE_BOOT;
    app->control = 0;
    memcpy(app->pulses, cfg->failsafe_pulses, sizeof app->pulses);
    app->n_acks = 0;
    app->n_commands = 0;
    app->n_refs = 0;
    app->has_fix = 0;
    app->has_fix_z = 0;
    app->has_yaw = 0;
    app->has_z = 0;
    app->yaw_rate = 0.0;
    app->has_vel = 0;
    app->fix_us = app->yaw_us = app->z_us = app->vel_us = 0;
    memset(app->samples, 0, sizeof app->samples);
    memset(app->stuck, 0, sizeof app->stuck);
    app->depth_fix.run = 0;
    memset(app->lost, 0, sizeof app->lost);
    app->ref_lost = 0;
    memset(app->heartbeats, 0, sizeof app->heartbeats);
    for (int i = 0; i < TASR_N_NODES; i++) {
        app->heartbeats[i].node_state = TASR_NODE_OPERATIONAL;
    }
    memset(app->node_bad, 0, sizeof app->node_bad);
    app->has_hold = 0;
    memset(app->pending, 0, sizeof app->pending);
    memset(app->accepted, 0, sizeof app->accepted);
    memset(app->missed, 0, sizeof app->missed);
    app->has_meas_xy = 0;
}

/* app._reset: the watchdog's reset (counters kept: backup registers on the board) */
static void reset(tasr_app_t *app, int64_t now)
{
    app->counters.watchdog_resets++;
    cold_start(app);
    app->origin_us = now;
}

int tasr_app_detect(tasr_app_t *app, const tasr_hal_t *hal, int check, int subject)
{
    const tasr_hal_t *outer = app->hal;
    app->hal = hal;
    int64_t now = micros(hal);
    int r = reaction[check];
    if (r == R_LOSE) {
        if (subject == TASR_SUBJECT_REFERENCE) {
            app->ref_lost = 1;
        } else if (subject == TASR_SUBJECT_FIX || subject == TASR_SUBJECT_YAW ||
                   subject == TASR_SUBJECT_DEPTH || subject == TASR_SUBJECT_VELOCITY) {
            int in = subject == TASR_SUBJECT_FIX     ? TASR_IN_FIX
                     : subject == TASR_SUBJECT_YAW   ? TASR_IN_YAW
                     : subject == TASR_SUBJECT_DEPTH ? TASR_IN_DEPTH
                                                     : TASR_IN_VELOCITY;
            app->lost[in] = 1;
            app->samples[in].accepted_run = 0; /* cleared by a new run of accepted samples */
        }
        update_state(app, now);
    } else if (r == R_NODE && subject == TASR_SUBJECT_ACT) {
        app->node_bad[TASR_NODE_ACT] = 1;
        update_state(app, now);
    } else if (r == R_RESET) {
        reset(app, now);
    }
    int was = app->seen_has[check][subject];
    int64_t last = app->seen[check][subject];
    app->seen_has[check][subject] = 1;
    app->seen[check][subject] = app->tick_index;
    app->hal = outer;
    if (was && last >= app->tick_index - 1) {
        return 0; /* the same onset goes on */
    }
    if (app->n_tick_detections < TASR_MAX_DETECTIONS) {
        tasr_detection_t *d = &app->tick_detections[app->n_tick_detections++];
        d->t_us = now;
        d->check = check;
        d->subject = subject;
        d->state = app->state;
    }
    app->counters.detections++;
    return 1;
}

static void detect(tasr_app_t *app, int check, int subject)
{
    tasr_app_detect(app, app->hal, check, subject);
}

/* app._current_reference: the newest reference due, else the first held */
static const tasr_reference_t *current_reference(const tasr_app_t *app, int64_t now)
{
    const tasr_reference_t *due = 0;
    for (int i = 0; i < app->n_refs; i++) {
        if (app->refs[i].t_us <= now) {
            due = &app->refs[i];
        }
    }
    if (due != 0) {
        return due;
    }
    return app->n_refs > 0 ? &app->refs[0] : 0;
}

/* app._input_ages: how old each input is [us] (has: 0 for None), per AGED_INPUTS (the
 * first four are app._ages, a report's) */
static void ages_of(const tasr_app_t *app, int64_t now, int has[TASR_N_AGED],
                    int64_t age[TASR_N_AGED])
{
    const tasr_reference_t *ref = current_reference(app, now);
    has[0] = ref != 0;
    age[0] = ref != 0 ? (now - ref->t_us > 0 ? now - ref->t_us : 0) : 0;
    has[1] = app->has_fix;
    age[1] = now - app->fix_us;
    has[2] = app->has_yaw;
    age[2] = now - app->yaw_us;
    has[3] = app->has_z;
    age[3] = now - app->z_us;
    has[4] = app->has_vel;
    age[4] = now - app->vel_us; /* since its frame arrived */
}

/* the stale and the lost limits per AGED_INPUTS [us] (app._stale_us, app._lost_us) */
static int64_t stale_limit(const tasr_app_config_t *cfg, int in)
{
    return in == TASR_IN_VELOCITY ? cfg->velocity_stale_us : cfg->stale_us[in];
}

static int64_t lost_limit(const tasr_app_config_t *cfg, int in)
{
    return in == TASR_IN_VELOCITY ? cfg->velocity_failsafe_us : cfg->failsafe_us[in];
}

/* app._update_state: the state machine's fault transitions */
static void update_state(tasr_app_t *app, int64_t now)
{
    if (!is_armed(app->state)) {
        return;
    }
    int depth_source = !app->lost[TASR_IN_DEPTH] || !app->lost[TASR_IN_FIX];
    /* the DVL is counted and flagged; the BSC baseline has no observer to stand in for the
     * DVL's u, w or the IMU's r: without them its inner loop (Eq. 34) runs on frozen values */
    int any_lost = app->lost[TASR_IN_FIX] || app->lost[TASR_IN_YAW] || app->lost[TASR_IN_DEPTH];
    int no_velocities =
        app->cfg->velocity_required && (app->lost[TASR_IN_VELOCITY] || app->lost[TASR_IN_YAW]);
    if (app->node_bad[TASR_NODE_ACT] || (is_control(app->state) && app->ref_lost) ||
        !depth_source || no_velocities || (app->state == TASR_STATE_ARMED && any_lost)) {
        app->state = TASR_STATE_FAILSAFE;
        app->control = 0;
        app->has_hold = 0;
        app->counters.failsafe_entries++;
    } else if (app->state == TASR_STATE_TRACKING && any_lost) {
        app->state = TASR_STATE_DEGRADED;
        app->counters.degraded_entries++;
        const tasr_reference_t *ref = current_reference(app, now);
        /* `self.z or 0.0`: None and both zeros give +0.0 */
        double z = ref != 0 ? ref->z : (app->has_z && app->z != 0.0 ? app->z : 0.0);
        double theta = ref != 0 ? ref->theta : (app->has_yaw && app->yaw != 0.0 ? app->yaw : 0.0);
        app->has_hold = 1;
        app->hold[0] = z;
        app->hold[1] = theta;
    }
}

/* --- inputs ------------------------------------------------------------------------------- */

/* app._refuse_now: a sample refused as it arrives */
static void refuse_now(tasr_app_t *app, int in, int check)
{
    tasr_refused_step(&app->samples[in]);
    app->counters.refused[in]++;
    if (in == TASR_IN_REFERENCE || !app->lost[in]) {
        detect(app, check, input_subject[in]);
    }
}

/* the receiver's drop listeners: app._on_uart_drop, then app._on_link_refusal */
static void on_uart_drop(void *ctx, int kind, int msg)
{
    tasr_app_t *app = ctx;
    int check = kind == TASR_MAV_NON_FINITE    ? TASR_CHECK_NAN
                : kind == TASR_MAV_OUT_OF_RANGE ? TASR_CHECK_RANGE
                                                : -1;
    int in = msg == TASR_MAV_RX_VISION_POSITION      ? TASR_IN_FIX
             : msg == TASR_MAV_RX_SET_POSITION_TARGET ? TASR_IN_REFERENCE
                                                      : -1;
    if (check >= 0 && in >= 0) {
        if (in == TASR_IN_FIX) {
            tasr_pending_t *p = &app->pending[TASR_IN_FIX];
            memset(p, 0, sizeof *p);
            p->has = 1;
            p->t_us = micros(app->hal);
            p->check = check;
        } else {
            refuse_now(app, TASR_IN_REFERENCE, check); /* references are judged on arrival */
        }
    }
    int link = kind == TASR_MAV_BAD_SIGNATURE || kind == TASR_MAV_UNSIGNED ||
                       kind == TASR_MAV_OVERLAP
                   ? TASR_CHECK_AUTH
               : kind == TASR_MAV_REPLAYED ? TASR_CHECK_REPLAY
               : kind == TASR_MAV_FUTURE   ? TASR_CHECK_FUTURE
                                           : -1;
    if (link >= 0) {
        int subject = in == TASR_IN_FIX         ? TASR_SUBJECT_FIX
                      : in == TASR_IN_REFERENCE ? TASR_SUBJECT_REFERENCE
                                                : TASR_SUBJECT_JETSON;
        detect(app, link, subject);
    }
}

/* app.reference_from_wire: the firmware's Reference from a SET_POSITION_TARGET_LOCAL_NED
 * (NED -> world: x + 0.0, 0.0 - y, 0.0 - z, so a zero never turns into -0.0) */
static void reference_from_wire(const tasr_mav_record_t *r, tasr_reference_t *ref)
{
    ref->t_us = (int64_t)r->u.ref.time_boot_ms * 1000;
    ref->x = (double)r->u.ref.x + 0.0;
    ref->y = 0.0 - (double)r->u.ref.y;
    ref->z = 0.0 - (double)r->u.ref.z;
    ref->vx = (double)r->u.ref.vx + 0.0;
    ref->vy = 0.0 - (double)r->u.ref.vy;
    ref->vz = 0.0 - (double)r->u.ref.vz;
    ref->ax = (double)r->u.ref.afx + 0.0;
    ref->ay = 0.0 - (double)r->u.ref.afy;
    ref->az = 0.0 - (double)r->u.ref.afz;
    ref->theta = 0.0 - (double)r->u.ref.yaw;
    ref->r = 0.0 - (double)r->u.ref.yaw_rate;
    ref->u = py_hypot(ref->vx, ref->vy);
    ref->u_dot = ref->u > 0.0 ? (ref->vx * ref->ax + ref->vy * ref->ay) / ref->u : 0.0;
    ref->w = ref->vz;
    ref->r_dot = 0.0; /* not on the wire (no jerk field): exact for piecewise-constant r_ref */
    ref->w_dot = ref->az;
}

/* app._reference_in */
static void reference_in(tasr_app_t *app, int64_t now, const tasr_reference_t *ref)
{
    int64_t v[3];
    int ok = mm(app, ref->x, &v[0]) && mm(app, ref->y, &v[1]) && mm(app, ref->z, &v[2]);
    if (ok && !(isfinite(ref->theta) && isfinite(ref->u) && isfinite(ref->r) &&
                isfinite(ref->w) && isfinite(ref->u_dot) && isfinite(ref->w_dot))) {
        ok = 0;
    }
    tasr_check_t verdict = tasr_sample_step(&app->cfg->health.reference,
                                            &app->samples[TASR_IN_REFERENCE], ok ? v : 0, 3,
                                            ref->t_us, now, 0);
    if (verdict != TASR_CHECK_NONE) {
        app->counters.refused[TASR_IN_REFERENCE]++;
        detect(app, verdict, TASR_SUBJECT_REFERENCE);
        return;
    }
    if (app->n_refs == 2) {
        app->refs[0] = app->refs[1];
        app->n_refs = 1;
    }
    app->refs[app->n_refs++] = *ref;
}

/* app._drain_uart */
static int64_t drain_uart(tasr_app_t *app, int64_t now)
{
    const tasr_hal_t *hal = app->hal;
    uint8_t data[TASR_MAV_READ_MAX];
    int len = (int)hal->uart_read(hal->ctx, data, sizeof data);
    tasr_mav_rx_feed(&app->rx, data, len, now);
    for (int i = 0; i < app->rx.n_records; i++) {
        const tasr_mav_record_t *r = &app->rx.records[i];
        if (r->msg == TASR_MAV_RX_SET_POSITION_TARGET) {
            tasr_reference_t ref;
            reference_from_wire(r, &ref);
            reference_in(app, now, &ref);
        } else if (r->msg == TASR_MAV_RX_VISION_POSITION) {
            double x = (double)r->u.fix.x + 0.0; /* fix_from_vision_position: NED -> world */
            double y = 0.0 - (double)r->u.fix.y;
            double z = 0.0 - (double)r->u.fix.z;
            int64_t future = now + app->cfg->health.fix.future_us;
            if (future < 0 || r->u.fix.usec > (uint64_t)future) {
                refuse_now(app, TASR_IN_FIX, TASR_CHECK_FUTURE); /* it must not hide the next */
            } else if (!app->has_fix || (int64_t)r->u.fix.usec >= app->fix_us) {
                tasr_pending_t *p = &app->pending[TASR_IN_FIX];
                memset(p, 0, sizeof *p);
                p->has = 1;
                p->t_us = (int64_t)r->u.fix.usec;
                p->dim = 2;
                p->has_value = mm(app, x, &p->value[0]) && mm(app, y, &p->value[1]);
                p->check = TASR_CHECK_NAN;
                p->has_fix = 1;
                p->fix[0] = x;
                p->fix[1] = y;
                p->fix[2] = z;
            }
        } else if (r->msg == TASR_MAV_RX_HEARTBEAT) {
            tasr_heartbeat_state_t *hb = &app->heartbeats[TASR_NODE_JETSON];
            memset(hb, 0, sizeof *hb);
            hb->has_last = 1;
            hb->last_us = now;
            hb->node_state = TASR_NODE_OPERATIONAL;
        } else if (app->n_commands < TASR_MAV_RX_MAX_RECORDS) {
            /* handled after every input of this tick is in (an arm checks freshness) */
            tasr_command_t *c = &app->commands[app->n_commands++];
            c->command = r->u.cmd.command;
            c->param1 = r->u.cmd.param1;
            c->param2 = r->u.cmd.param2;
            c->sysid = r->sysid;
            c->compid = r->compid;
        }
    }
    return len;
}

/* the CAN receiver's drop listener: app._on_can_refusal */
static void on_can_drop(void *ctx, int kind, int index, int64_t t_us)
{
    (void)t_us;
    tasr_app_t *app = ctx;
    int check = kind == TASR_CAN_COUNTER_CONFLICT || kind == TASR_CAN_REPLAYED ? TASR_CHECK_COUNTER
                : kind == TASR_CAN_FILTERED || kind == TASR_CAN_UNKNOWN_ID   ? TASR_CHECK_FILTER
                                                                             : -1;
    if (check >= 0) {
        int subject = index >= 0 ? app->cfg->can_rx[index].subject : TASR_SUBJECT_STM32;
        detect(app, check, subject);
    }
}

static int input_of_role(int role)
{
    return role == TASR_CAN_ROLE_YAW     ? TASR_IN_YAW
           : role == TASR_CAN_ROLE_DEPTH ? TASR_IN_DEPTH
                                         : TASR_IN_VELOCITY;
}

/* app._dropped_can: a sensor frame with a valid E2E but a value outside its field */
static void dropped_can(tasr_app_t *app, const tasr_can_frame_t *frame)
{
    const tasr_app_config_t *cfg = app->cfg;
    int index = -1;
    for (int i = 0; i < cfg->n_can_rx; i++) {
        if (cfg->can_rx[i].frame_id == frame->arbitration_id &&
            cfg->can_rx[i].role != TASR_CAN_ROLE_HEARTBEAT) {
            index = i;
        }
    }
    if (index < 0) {
        return;
    }
    uint32_t out = app->can_rx.ids[index].counters[TASR_CAN_OUT_OF_RANGE];
    if (out == app->range_drops[index]) {
        return; /* dropped for its DLC, CRC or counter: a link fault, not a reading */
    }
    app->range_drops[index] = out;
    int64_t raw[TASR_CAN_MAX_SIGNALS];
    tasr_glue_can_unpack_payload(frame->arbitration_id, frame->data, frame->dlc, raw);
    const tasr_can_rx_entry_t *e = &cfg->can_rx[index];
    int marker = 0; /* a value signal at its invalid marker: no reading */
    for (int k = 0; k < e->n_values; k++) {
        int64_t v = raw[e->value_index[k]];
        marker |= v == e->markers[k][0] || v == e->markers[k][1];
    }
    tasr_pending_t *p = &app->pending[input_of_role(e->role)];
    memset(p, 0, sizeof *p);
    p->has = 1;
    p->t_us = (int64_t)frame->timestamp_us;
    p->check = marker ? TASR_CHECK_NAN : TASR_CHECK_RANGE;
}

/* app._drain_can */
static int64_t drain_can(tasr_app_t *app)
{
    const tasr_hal_t *hal = app->hal;
    const tasr_app_config_t *cfg = app->cfg;
    int64_t n = 0;
    tasr_can_frame_t frame;
    while (hal->can_recv(hal->ctx, &frame)) {
        n++;
        tasr_can_decoded_t d;
        if (!tasr_can_rx_feed(&app->can_rx, &frame, &d)) {
            dropped_can(app, &frame);
            continue;
        }
        const tasr_can_rx_entry_t *e = &cfg->can_rx[d.index];
        if (e->role != TASR_CAN_ROLE_HEARTBEAT) {
            /* yaw (its rate judged with it and kept with it), depth, the DVL's u and w */
            tasr_pending_t *p = &app->pending[input_of_role(e->role)];
            memset(p, 0, sizeof *p);
            p->has = 1;
            p->t_us = d.timestamp_us;
            p->has_value = 1;
            p->check = TASR_CHECK_NAN;
            if (e->role == TASR_CAN_ROLE_YAW) {
                p->dim = 1;
                p->value[0] = d.raw[e->value_index[0]];
                p->rate = d.raw[e->value_index[1]];
            } else {
                p->dim = e->n_values;
                for (int k = 0; k < e->n_values; k++) {
                    p->value[k] = d.raw[e->value_index[k]];
                }
            }
        } else {
            int32_t flags = (int32_t)d.raw[e->flags_index];
            tasr_heartbeat_received(&app->heartbeats[e->node], d.timestamp_us,
                                    (int32_t)d.raw[e->value_index[0]], flags);
            if (e->node == TASR_NODE_ACT && (flags & ACT_FLAG_AUTH_FAILED)) {
                detect(app, TASR_CHECK_AUTH, TASR_SUBJECT_ACT); /* it refused commands */
            }
        }
    }
    return n;
}

/* --- judging the samples ---------------------------------------------------------------- */

/* app._judge: this tick's newest sample of an input; 1 when one was accepted */
static int judge(tasr_app_t *app, int in, int64_t now, const int64_t *predicted)
{
    const tasr_app_config_t *cfg = app->cfg;
    tasr_pending_t pending = app->pending[in];
    app->pending[in].has = 0;
    tasr_sample_state_t *s = &app->samples[in];
    if (!pending.has) {
        tasr_missed_step(s);
        return 0;
    }
    const tasr_sample_limits_t *lim = in == TASR_IN_FIX     ? &cfg->health.fix
                                      : in == TASR_IN_YAW   ? &cfg->health.yaw
                                      : in == TASR_IN_DEPTH ? &cfg->health.depth
                                                            : &cfg->health.velocity;
    tasr_check_t verdict;
    if (!pending.has_value) { /* refused by its decoder */
        tasr_refused_step(s);
        verdict = (tasr_check_t)pending.check;
    } else {
        verdict = tasr_sample_step(lim, s, pending.value, pending.dim, pending.t_us, now,
                                   predicted);
    }
    if (verdict == TASR_CHECK_NONE) {
        return 1;
    }
    app->counters.refused[in]++;
    if (app->lost[in]) {
        return 0; /* a lost input's refusals are counted, not reported again */
    }
    detect(app, verdict, input_subject[in]);
    if (s->refused_run >= cfg->health.refused_run_lost) {
        detect(app, TASR_CHECK_LOST, input_subject[in]);
    }
    return 0;
}

/* app._stuck */
static void stuck(tasr_app_t *app, int in, const int64_t *value, int dim, int64_t expected)
{
    const tasr_health_params_t *h = &app->cfg->health;
    const tasr_stuck_limits_t *lim = in == TASR_IN_FIX   ? &h->fix_stuck
                                     : in == TASR_IN_YAW ? &h->yaw_stuck
                                                         : &h->depth_stuck;
    if (tasr_stuck_step(lim, &app->stuck[in], value, dim, expected) && !app->lost[in]) {
        detect(app, TASR_CHECK_STUCK, input_subject[in]);
    }
}

/* prediction.Prediction of the running law (None: no law, not started, or BSC) */
typedef struct {
    int has;
    double theta; /* [rad] the yaw LESO's z1, continuous */
    double z;     /* [m] the heave LESO's z1 */
    double x;     /* [m] the fix advanced by the surge observer */
    double y;
} prediction_t;

/* prediction.predict / _from_q: the last position the law used advanced by s_hat - s
 * along the heading midway between the last theta and theta_hat (Eq. 45 in reverse) */
static prediction_t predict(const tasr_app_t *app)
{
    prediction_t p = {0, 0.0, 0.0, 0.0, 0.0};
    const tasr_control_state_t *s = &app->law.law;
    if (!app->control || !s->started || app->cfg->chain.law.kind == TASR_BSC) {
        return p;
    }
    const double a = (double)(1 << TASR_ANGLE_FRAC);
    const double q = (double)(1 << TASR_POS_FRAC);
    double theta = s->leso_r.z1 / a;
    double ds = q_wrap32((int64_t)s->leso_u.z1 - s->s) / q; /* the arc length is modular */
    double mid = 0.5 * (s->theta / a + theta);
    p.has = 1;
    p.theta = theta;
    p.z = s->leso_w.z1 / q;
    p.x = s->x_prev / q + ds * cos(mid);
    p.y = s->y_prev / q + ds * sin(mid);
    return p;
}

/* app._judge_inputs */
static prediction_t judge_inputs(tasr_app_t *app, int64_t now)
{
    const tasr_app_config_t *cfg = app->cfg;
    prediction_t none = {0, 0.0, 0.0, 0.0, 0.0};
    prediction_t pred = is_control(app->state) ? predict(app) : none;
    const tasr_reference_t *ref = current_reference(app, now);
    int tracking = app->state == TASR_STATE_TRACKING && ref != 0;
    /* the fix (x, y in mm) against the last position advanced by the surge observer, not
     * while the surge channel rests in DEGRADED (it predicts no motion then) */
    tasr_pending_t fix_pending = app->pending[TASR_IN_FIX];
    int surge_rests = app->state == TASR_STATE_DEGRADED &&
                      (app->lost[TASR_IN_FIX] || app->lost[TASR_IN_YAW]);
    int64_t pxy[2];
    int has_pxy = pred.has && !surge_rests && mm(app, pred.x, &pxy[0]) && mm(app, pred.y, &pxy[1]);
    int ok = judge(app, TASR_IN_FIX, now, has_pxy ? pxy : 0);
    if (ok && fix_pending.has && fix_pending.has_fix) {
        app->has_fix = 1;
        app->fix[0] = fix_pending.fix[0];
        app->fix[1] = fix_pending.fix[1];
        app->has_fix_z = 1;
        app->fix_z = fix_pending.fix[2];
        app->fix_us = fix_pending.t_us;
        int64_t expected =
            ref != 0 ? py_round(fabs(ref->u) * CONTROL_PERIOD_US * 1e-6 * cfg->mm_per_m) : 0;
        stuck(app, TASR_IN_FIX, fix_pending.value, 2, tracking ? expected : 0);
    }
    app->accepted[TASR_IN_FIX] = ok;
    /* the yaw (1e-4 rad) against the yaw observer's theta_hat, wrapped */
    tasr_pending_t yaw_pending = app->pending[TASR_IN_YAW];
    int64_t p_yaw = pred.has ? py_round(wrap_pi(pred.theta) / cfg->yaw_lsb_rad) : 0;
    ok = judge(app, TASR_IN_YAW, now, pred.has ? &p_yaw : 0);
    if (ok && yaw_pending.has && yaw_pending.has_value) {
        int64_t raw = yaw_pending.value[0];
        app->has_yaw = 1;
        app->yaw = (double)raw * cfg->yaw_lsb_rad;
        app->yaw_us = yaw_pending.t_us;
        app->yaw_rate = (double)yaw_pending.rate * cfg->yaw_rate_lsb_rad_s;
        int64_t expected =
            ref != 0 ? py_round(fabs(ref->r) * CONTROL_PERIOD_US * 1e-6 / cfg->yaw_lsb_rad) : 0;
        stuck(app, TASR_IN_YAW, &raw, 1, tracking ? expected : 0);
    }
    app->accepted[TASR_IN_YAW] = ok;
    /* the depth (positive down) against the heave observer's z_hat, and the fix's z */
    tasr_pending_t depth_pending = app->pending[TASR_IN_DEPTH];
    int64_t p_depth = pred.has ? py_round(-pred.z / cfg->depth_lsb_m) : 0;
    ok = judge(app, TASR_IN_DEPTH, now, pred.has ? &p_depth : 0);
    if (ok && depth_pending.has && depth_pending.has_value) {
        int64_t raw = depth_pending.value[0];
        app->has_z = 1;
        app->z = (double)(-raw) * cfg->depth_lsb_m;
        app->z_us = depth_pending.t_us;
        int64_t expected =
            ref != 0 ? py_round(fabs(ref->w) * CONTROL_PERIOD_US * 1e-6 / cfg->depth_lsb_m) : 0;
        stuck(app, TASR_IN_DEPTH, &raw, 1, tracking ? expected : 0);
        int64_t fix_depth; /* app._raw: the fix's depth in the depth's raw unit */
        double fz = -app->fix_z;
        int has_fix_depth = app->has_fix_z && isfinite(fz);
        fix_depth = has_fix_depth ? py_round(fz / cfg->depth_lsb_m) : 0;
        int fix_fresh = app->has_fix && now - app->fix_us <= cfg->stale_us[TASR_IN_FIX];
        if (has_fix_depth && fix_fresh && !app->lost[TASR_IN_FIX]) {
            if (tasr_agree_step(&cfg->health.depth_fix, &app->depth_fix, raw, fix_depth) &&
                !app->lost[TASR_IN_DEPTH]) {
                detect(app, TASR_CHECK_CROSS_CHECK, TASR_SUBJECT_DEPTH);
            }
        }
    }
    app->accepted[TASR_IN_DEPTH] = ok;
    /* the DVL's u, w: plausibility only, no observer predicts them */
    tasr_pending_t vel_pending = app->pending[TASR_IN_VELOCITY];
    ok = judge(app, TASR_IN_VELOCITY, now, 0);
    if (ok && vel_pending.has && vel_pending.has_value) {
        app->has_vel = 1;
        app->vel[0] = (double)vel_pending.value[0] * cfg->velocity_lsb_m_s;
        app->vel[1] = (double)vel_pending.value[1] * cfg->velocity_lsb_m_s;
        app->vel_us = vel_pending.t_us;
    }
    app->accepted[TASR_IN_VELOCITY] = ok;
    return pred;
}

/* app._clear_lost: in BOOT, a lost input healthy again for a while is cleared */
static void clear_lost(tasr_app_t *app, const int has[TASR_N_AGED],
                       const int64_t age[TASR_N_AGED])
{
    const tasr_app_config_t *cfg = app->cfg;
    for (int in = TASR_IN_FIX; in <= TASR_IN_VELOCITY; in++) {
        if (app->lost[in] && app->samples[in].accepted_run >= cfg->health.accepted_run_cleared &&
            has[in] && age[in] <= stale_limit(cfg, in)) {
            app->lost[in] = 0;
            detect(app, TASR_CHECK_CLEARED, input_subject[in]);
        }
    }
}

/* --- freshness, nodes, commands ------------------------------------------------------------ */

static int64_t grace_end(const tasr_app_t *app)
{
    return app->origin_us + app->cfg->boot_grace_us;
}

/* app._watch_freshness */
static void watch_freshness(tasr_app_t *app, int64_t now, const int has[TASR_N_AGED],
                            const int64_t age[TASR_N_AGED])
{
    const tasr_app_config_t *cfg = app->cfg;
    int counting = app->state != TASR_STATE_BOOT || now >= grace_end(app);
    for (int in = 0; in < TASR_N_AGED; in++) {
        if (in == TASR_IN_REFERENCE && app->state == TASR_STATE_BOOT) {
            continue; /* the reference stream only matters once armed */
        }
        if (!counting || (has[in] && age[in] <= stale_limit(cfg, in))) {
            if (in == TASR_IN_REFERENCE) {
                app->ref_lost = 0;
            }
            continue;
        }
        app->counters.stale[in]++;
        if (in == TASR_IN_REFERENCE && !is_armed(app->state)) {
            continue; /* FAILSAFE: the Jetson's silence is already answered */
        }
        if (in != TASR_IN_REFERENCE && app->lost[in]) {
            continue; /* a lost input's age is counted, not reported again */
        }
        detect(app, TASR_CHECK_STALE, input_subject[in]);
        if (!has[in] || age[in] > lost_limit(cfg, in)) {
            if (in == TASR_IN_REFERENCE) {
                if (is_control(app->state)) {
                    detect(app, TASR_CHECK_LOST, TASR_SUBJECT_REFERENCE);
                }
            } else if (!app->lost[in]) {
                detect(app, TASR_CHECK_LOST, input_subject[in]);
            }
        }
    }
}

/* app._watch_nodes: act, imu, depth node, then the Jetson */
static void watch_nodes(tasr_app_t *app, int64_t now)
{
    const tasr_health_params_t *lim = &app->cfg->health;
    for (int node = 0; node < TASR_N_NODES; node++) {
        tasr_heartbeat_state_t hb = app->heartbeats[node];
        int64_t timeout = node == TASR_NODE_JETSON ? lim->jetson_heartbeat_timeout_us
                                                   : lim->node_heartbeat_timeout_us;
        int silent = tasr_heartbeat_silent(&hb, now, timeout, app->origin_us);
        silent = silent && now >= grace_end(app);
        int faulty = tasr_heartbeat_faulty(&hb, node == TASR_NODE_ACT ? lim->act_safe_heartbeats : 0);
        int bad = silent || faulty;
        if (bad) {
            detect(app, TASR_CHECK_HEARTBEAT, node_subject[node]);
            int sensor = node_input[node];
            if (faulty && sensor >= 0 && !app->lost[sensor]) {
                detect(app, TASR_CHECK_LOST, input_subject[sensor]); /* its sensor failed */
            }
        } else if (app->node_bad[node]) {
            detect(app, TASR_CHECK_CLEARED, node_subject[node]);
        }
        app->node_bad[node] = bad;
    }
}

/* app._inputs_healthy: fix, yaw and depth fresh, not lost, their last sample accepted;
 * the actuator node heard and well */
static int inputs_healthy(const tasr_app_t *app, const int has[TASR_N_AGED],
                          const int64_t age[TASR_N_AGED])
{
    for (int in = TASR_IN_FIX; in <= TASR_IN_VELOCITY; in++) {
        if (in == TASR_IN_VELOCITY && !app->cfg->velocity_required) {
            continue; /* the DVL only for a law that needs it */
        }
        if (!has[in] || age[in] > stale_limit(app->cfg, in) || app->lost[in]) {
            return 0;
        }
        if (app->samples[in].refused_run) {
            return 0;
        }
    }
    return app->heartbeats[TASR_NODE_ACT].has_last && !app->node_bad[TASR_NODE_ACT];
}

/* app._command */
static void command(tasr_app_t *app, const tasr_command_t *cmd)
{
    app->counters.commands++;
    int result = MAV_RESULT_UNSUPPORTED;
    int32_t param2 = 0;
    if (cmd->command == MAV_CMD_COMPONENT_ARM_DISARM && cmd->param1 == 1.0f) { /* arm */
        int healthy = 0;
        if (app->state == TASR_STATE_BOOT) {
            int has[TASR_N_AGED];
            int64_t age[TASR_N_AGED];
            ages_of(app, micros(app->hal), has, age);
            healthy = inputs_healthy(app, has, age);
        }
        if (healthy) {
            app->state = TASR_STATE_ARMED;
            result = MAV_RESULT_ACCEPTED;
        } else if (is_armed(app->state)) {
            result = MAV_RESULT_ACCEPTED; /* already armed */
        } else {
            app->counters.arm_refused++;
            result = MAV_RESULT_TEMPORARILY_REJECTED;
            param2 = app->state; /* FAILSAFE: disarm first; BOOT: inputs not healthy */
        }
    } else if (cmd->command == MAV_CMD_COMPONENT_ARM_DISARM) { /* disarm */
        app->state = TASR_STATE_BOOT;
        app->control = 0;
        app->has_hold = 0;
        app->ref_lost = 0;
        memset(&app->samples[TASR_IN_REFERENCE], 0, sizeof app->samples[0]); /* a new stream */
        result = MAV_RESULT_ACCEPTED;
    } else if (cmd->command == MAV_CMD_DO_SET_MODE) {
        result = (int64_t)cmd->param2 == MODE_TRACKING ? MAV_RESULT_ACCEPTED : MAV_RESULT_DENIED;
    }
    if (app->n_acks < TASR_MAV_RX_MAX_RECORDS) {
        tasr_ack_t *a = &app->acks[app->n_acks++];
        a->command = cmd->command;
        a->result = result;
        a->sysid = cmd->sysid;
        a->compid = cmd->compid;
        a->param2 = param2;
    }
}

/* --- the law ------------------------------------------------------------------------------ */

/* a fresh law (app.control_factory): the state of a law that never ran */
static void start_law(tasr_app_t *app)
{
    memset(&app->law, 0, sizeof app->law);
    app->control = 1;
    app->law_started = 1;
}

/* prediction.rest_channels: the observer channels of the lost inputs at rest */
static void rest_lost_channels(tasr_app_t *app)
{
    int yaw_lost = app->lost[TASR_IN_YAW];
    tasr_control_state_t *s = &app->law.law;
    if (app->lost[TASR_IN_FIX] || yaw_lost) {
        s->leso_u.z2 = 0;
        s->leso_u.z3 = 0;
    }
    if (yaw_lost) {
        s->leso_r.z2 = 0;
        s->leso_r.z3 = 0;
    }
}

/* app._gaps: each channel's missed ticks before this sample (0 for a predicted one), the
 * runs counted on; no prediction (a fresh law, no observer): no runs */
static void count_gaps(tasr_app_t *app, const int predicted[3], int observing, int32_t gaps[3])
{
    for (int i = 0; i < 3; i++) {
        gaps[i] = 0;
        if (!observing) {
            app->missed[i] = 0;
        } else if (predicted[i]) {
            app->missed[i]++;
        } else {
            gaps[i] = app->missed[i];
            app->missed[i] = 0;
        }
    }
}

/* app._measurement: each accepted new sample, else the prediction, else the last sample;
 * without the heading the position is not used either; each observer channel's gap */
static void measurement(tasr_app_t *app, const prediction_t *pred, double m[7], int32_t gaps[3])
{
    const int32_t *acc = app->accepted;
    const int32_t *lost = app->lost;
    int predicted[3] = {0, 0, 0}; /* surge, yaw, heave */
    if (acc[TASR_IN_FIX] && !lost[TASR_IN_FIX] && !lost[TASR_IN_YAW]) {
        m[0] = app->fix[0];
        m[1] = app->fix[1];
    } else if (pred->has) {
        m[0] = pred->x;
        m[1] = pred->y;
        predicted[0] = 1;
    } else {
        m[0] = app->fix[0];
        m[1] = app->fix[1];
    }
    if (acc[TASR_IN_DEPTH] && !lost[TASR_IN_DEPTH]) {
        m[2] = app->z;
    } else if (lost[TASR_IN_DEPTH] && acc[TASR_IN_FIX] && !lost[TASR_IN_FIX] && app->has_fix_z) {
        m[2] = app->fix_z; /* the fix's z stands in for a lost depth sensor */
    } else if (pred->has) {
        m[2] = pred->z;
        predicted[2] = 1;
    } else {
        m[2] = app->z;
    }
    if (acc[TASR_IN_YAW] && !lost[TASR_IN_YAW]) {
        m[3] = app->yaw;
    } else if (pred->has) {
        m[3] = wrap_pi(pred->theta);
        predicted[1] = 1;
    } else {
        m[3] = app->yaw;
    }
    /* the velocities (the BSC baseline's feedback; the LESO laws ignore them): the last
     * accepted samples, held (the state machine fails safe when a law needs them lost) */
    m[4] = app->has_vel ? app->vel[0] : 0.0;
    m[5] = app->yaw_rate;
    m[6] = app->has_vel ? app->vel[1] : 0.0;
    count_gaps(app, predicted, pred->has, gaps);
}

/* FixedControlLaw.tick / FixedControlChain.tick: the HAL edge (float32, lroundf, counted),
 * then the law, or the chain with the allocation and the PWM map */
static void law_tick(tasr_app_t *app, int64_t now, const double m[7], const int32_t gaps[3],
                     const tasr_reference_t *ref)
{
    const tasr_app_config_t *cfg = app->cfg;
    tasr_app_report_t *rep = &app->report;
    tasr_chain_state_t *cs = &app->law;
    const float fm[7] = {(float)m[0], (float)m[1], (float)m[2], (float)m[3],
                         (float)m[4], (float)m[5], (float)m[6]};
    const float fr[10] = {(float)ref->x, (float)ref->y,     (float)ref->z,     (float)ref->theta,
                          (float)ref->u, (float)ref->r,     (float)ref->w,     (float)ref->u_dot,
                          (float)ref->r_dot, (float)ref->w_dot};
    tasr_meas_q_t mq;
    tasr_ref_q_t rq;
    tasr_edge_measurement(now, fm, &mq, cs->law.sat);
    memcpy(mq.gaps, gaps, sizeof mq.gaps);
    tasr_edge_reference(ref->t_us, fr, &rq, cs->law.sat);
    rep->branch_before = cs->branch;
    if (cfg->full_chain) {
        tasr_allocation_t alloc;
        tasr_chain_tick(&cfg->chain, cs, &mq, &rq, &rep->out, &alloc, rep->pulses);
        rep->applied[0] = alloc.tau_u_q;
        rep->applied[1] = alloc.tau_w_q;
        rep->applied[2] = alloc.tau_r_q;
        rep->has_law_pulses = 1;
    } else {
        tasr_law_tick(&cfg->chain.law, &cs->law, &mq, &rq, &rep->out);
        rep->applied[0] = rep->out.tau_u;
        rep->applied[1] = rep->out.tau_w;
        rep->applied[2] = rep->out.tau_r;
        rep->has_law_pulses = 0;
    }
    rep->branch_after = cs->branch;
    memcpy(rep->chain_counters, cs->counters, sizeof rep->chain_counters);
    rep->allocation_reduced_ticks = cs->allocation_reduced_ticks;
    rep->has_result = 1;
}

/* --- outputs ------------------------------------------------------------------------------ */

static int64_t sat_signed(int64_t raw, int bits)
{
    int64_t top = ((int64_t)1 << bits) - 1;
    return raw > top ? top : raw < -top - 1 ? -top - 1 : raw;
}

static int64_t ages_stale(const tasr_app_t *app)
{
    int has[TASR_N_AGED];
    int64_t age[TASR_N_AGED];
    ages_of(app, micros(app->hal), has, age);
    for (int in = 0; in < TASR_N_AGED; in++) {
        if (!has[in] || age[in] > stale_limit(app->cfg, in)) {
            return 1;
        }
    }
    return 0;
}

/* app._fault_flags */
static int64_t fault_flags(const tasr_app_t *app)
{
    int stale = (int)ages_stale(app);
    int faulted = app->lost[TASR_IN_FIX] || app->lost[TASR_IN_YAW] || app->lost[TASR_IN_DEPTH] ||
                  app->lost[TASR_IN_VELOCITY] || app->node_bad[TASR_NODE_ACT];
    return (stale ? FAULT_FLAG_STALE : 0) |
           (app->counters.saturated_ticks ? FAULT_FLAG_SATURATED : 0) |
           (faulted ? FAULT_FLAG_FAULT : 0);
}

/* app.input_ok: fresh, not lost and its last sample accepted */
static int input_ok(const tasr_app_t *app, int in)
{
    int has[TASR_N_AGED];
    int64_t age[TASR_N_AGED];
    ages_of(app, micros(app->hal), has, age);
    return has[in] && age[in] <= stale_limit(app->cfg, in) && !app->lost[in] &&
           app->samples[in].refused_run == 0;
}

typedef struct {
    uint32_t fid[TASR_CAN_PWM_FRAMES + 1];
    uint8_t data[TASR_CAN_PWM_FRAMES + 1][TASR_CAN_MAX_DLC];
    uint8_t dlc[TASR_CAN_PWM_FRAMES + 1];
    int n;
} commands_t;

static void can_send(tasr_app_t *app, uint32_t fid, const uint8_t *data, int dlc)
{
    const tasr_hal_t *hal = app->hal;
    if (!hal->can_send(hal->ctx, fid, data, (uint8_t)dlc)) {
        app->counters.can_tx_dropped++;
    }
}

/* PwmAuthenticator.auth_raw: the freshness value (the signing time) and the MAC over the
 * tick's authenticated frames, in (id, payload) order */
static void auth_raw(tasr_app_t *app, const commands_t *cmds, int64_t now, int64_t raw[2])
{
    const tasr_app_config_t *cfg = app->cfg;
    int64_t fv = tasr_signing_next(&app->signing_clock, now);
    int order[TASR_CAN_PWM_FRAMES + 1];
    int n = 0;
    for (int i = 0; i < cmds->n; i++) {
        int mine = 0;
        for (int k = 0; k < cfg->n_authenticated; k++) {
            mine |= cfg->authenticated_ids[k] == cmds->fid[i];
        }
        if (!mine) {
            continue;
        }
        int j = n++; /* insertion: sorted by id, then payload */
        while (j > 0) {
            int o = order[j - 1];
            int later = cmds->fid[o] > cmds->fid[i] ||
                        (cmds->fid[o] == cmds->fid[i] &&
                         memcmp(cmds->data[o], cmds->data[i], cmds->dlc[i]) > 0);
            if (!later) {
                break;
            }
            order[j] = o;
            j--;
        }
        order[j] = i;
    }
    uint8_t head[8];
    uint8_t ids[TASR_CAN_PWM_FRAMES + 1][2];
    const uint8_t *parts[1 + 2 * (TASR_CAN_PWM_FRAMES + 1)];
    uint32_t lens[1 + 2 * (TASR_CAN_PWM_FRAMES + 1)];
    head[0] = (uint8_t)cfg->auth_data_id;
    head[1] = (uint8_t)(cfg->auth_data_id >> 8);
    for (int b = 0; b < 6; b++) {
        head[2 + b] = (uint8_t)((uint64_t)fv >> (8 * b));
    }
    int np = 0;
    parts[np] = head;
    lens[np++] = 8;
    for (int k = 0; k < n; k++) {
        int i = order[k];
        ids[k][0] = (uint8_t)cmds->fid[i];
        ids[k][1] = (uint8_t)(cmds->fid[i] >> 8);
        parts[np] = ids[k];
        lens[np++] = 2;
        parts[np] = cmds->data[i];
        lens[np++] = cmds->dlc[i];
    }
    uint8_t mac[32];
    tasr_hmac_sha256(cfg->pwm_key, parts, lens, np, mac);
    raw[0] = fv & ((1 << 20) - 1); /* Freshness: the low 20 bits */
    raw[1] = (int64_t)((uint32_t)mac[0] | ((uint32_t)mac[1] << 8) | ((uint32_t)mac[2] << 16) |
                       ((uint32_t)mac[3] << 24));
}

/* the encoder's saturation of a float field (MavlinkEncoder._saturated): beyond its limit
 * it is sent at the limit, NaN as 0 */
static double saturate(double v, double bound, int *changed)
{
    if (-bound <= v && v <= bound) {
        return v;
    }
    *changed = 1;
    return v > 0 ? bound : v < 0 ? -bound : 0.0;
}

static int emit(tasr_app_t *app, tasr_mav_tx_msg_t msg, const void *payload, int64_t now,
                int used)
{
    if (used + TASR_MAV_MAX_FRAME > TASR_APP_TX_BUF) {
        return used; /* cannot happen: the buffer holds a tick's acks and telemetry */
    }
    return used + tasr_mav_tx_encode(&app->tx, msg, payload, now, &app->tx_buf[used]);
}

/* app._encode of one schedule row; the frames appended to tx_buf from used on */
static int encode(tasr_app_t *app, int key, int64_t now, int used)
{
    const tasr_app_report_t *rep = &app->report;
    const tasr_control_out_t *o = rep->has_result ? &rep->out : 0;
    const double A = (double)(1 << TASR_ANGLE_FRAC);
    const double P = (double)(1 << TASR_POS_FRAC);
    const double V = (double)(1 << TASR_VEL_FRAC);
    const double D = (double)(1 << TASR_DOT_FRAC);
    const uint32_t boot_ms = (uint32_t)((uint64_t)(now / 1000) & 0xFFFFFFFFu);
    switch (key) {
    case TASR_TM_HEARTBEAT: {
        static const uint8_t status[5] = {MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_ACTIVE,
                                          MAV_STATE_CRITICAL, MAV_STATE_CRITICAL};
        mavlink_heartbeat_t hb;
        memset(&hb, 0, sizeof hb);
        hb.type = MAV_TYPE_SUBMARINE;
        hb.autopilot = MAV_AUTOPILOT_GENERIC;
        hb.base_mode = (uint8_t)(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED |
                                 (is_armed(app->state) ? MAV_MODE_FLAG_SAFETY_ARMED : 0));
        hb.custom_mode = (uint32_t)app->state;
        hb.system_status = status[app->state];
        hb.mavlink_version = 3; /* MAVLink 2 senders */
        return emit(app, TASR_MAV_TX_HEARTBEAT, &hb, now, used);
    }
    case TASR_TM_ATTITUDE: {
        double theta = o != 0 ? o->theta / A : (app->has_yaw && app->yaw != 0.0 ? app->yaw : 0.0);
        double r = o != 0 ? o->z2r / V : 0.0;
        double yaw = 0.0 - wrap_pi(theta); /* attitude_from_yaw: world -> NED */
        double yawspeed = 0.0 - r;
        const double pi32 = (double)(float)PI; /* float32(pi) > pi: a wrapped pi passes */
        const double w = 20.0; /* [rad/s] FieldLimits.yaw_rate_rad_s */
        int changed = 0;
        yaw = saturate(yaw, pi32, &changed);
        yawspeed = saturate(yawspeed, w, &changed);
        if (changed) {
            tasr_mav_tx_count_saturated(&app->tx, TASR_MAV_TX_ATTITUDE);
        }
        mavlink_attitude_t att;
        memset(&att, 0, sizeof att);
        att.time_boot_ms = boot_ms;
        att.yaw = (float)yaw;
        att.yawspeed = (float)yawspeed;
        return emit(app, TASR_MAV_TX_ATTITUDE, &att, now, used);
    }
    case TASR_TM_LOCAL_POSITION: {
        if (o == 0 || !app->has_meas_xy) {
            return used;
        }
        double theta = o->theta / A;
        double u = o->z2u / V;
        double v[6] = {app->meas_xy[0] + 0.0, 0.0 - app->meas_xy[1], 0.0 - o->z1w / P,
                       u * cos(theta) + 0.0, 0.0 - u * sin(theta), 0.0 - o->z2w / V};
        const double bound[6] = {1000.0, 1000.0, 1000.0, 10.0, 10.0, 10.0}; /* FieldLimits */
        int changed = 0;
        for (int i = 0; i < 6; i++) {
            v[i] = saturate(v[i], bound[i], &changed);
        }
        if (changed) {
            tasr_mav_tx_count_saturated(&app->tx, TASR_MAV_TX_LOCAL_POSITION);
        }
        mavlink_local_position_ned_t lp;
        lp.time_boot_ms = boot_ms;
        lp.x = (float)v[0];
        lp.y = (float)v[1];
        lp.z = (float)v[2];
        lp.vx = (float)v[3];
        lp.vy = (float)v[4];
        lp.vz = (float)v[5];
        return emit(app, TASR_MAV_TX_LOCAL_POSITION, &lp, now, used);
    }
    case TASR_TM_SERVO_PORT0:
    case TASR_TM_SERVO_PORT1: {
        mavlink_servo_output_raw_t s;
        memset(&s, 0, sizeof s);
        s.time_usec = (uint32_t)((uint64_t)now & 0xFFFFFFFFu);
        s.port = key == TASR_TM_SERVO_PORT0 ? 0 : 1;
        const uint16_t *p = key == TASR_TM_SERVO_PORT0 ? &app->pulses[0] : &app->pulses[16];
        uint16_t ch[16] = {0};
        for (int i = 0; i < (key == TASR_TM_SERVO_PORT0 ? 16 : 2); i++) {
            ch[i] = p[i];
        }
        s.servo1_raw = ch[0];
        s.servo2_raw = ch[1];
        s.servo3_raw = ch[2];
        s.servo4_raw = ch[3];
        s.servo5_raw = ch[4];
        s.servo6_raw = ch[5];
        s.servo7_raw = ch[6];
        s.servo8_raw = ch[7];
        s.servo9_raw = ch[8];
        s.servo10_raw = ch[9];
        s.servo11_raw = ch[10];
        s.servo12_raw = ch[11];
        s.servo13_raw = ch[12];
        s.servo14_raw = ch[13];
        s.servo15_raw = ch[14];
        s.servo16_raw = ch[15];
        return emit(app, TASR_MAV_TX_SERVO_OUTPUT_RAW, &s, now, used);
    }
    case TASR_TM_LESO_DEBUG: {
        if (o == 0) {
            return used;
        }
        double v[3] = {o->z3u / D, o->z3r / D, o->z3w / D};
        int changed = 0;
        for (int i = 0; i < 3; i++) {
            v[i] = saturate(v[i], 1.0e6, &changed); /* FieldLimits.debug_abs_max */
        }
        if (changed) {
            tasr_mav_tx_count_saturated(&app->tx, TASR_MAV_TX_DEBUG_VECT);
        }
        mavlink_debug_vect_t d;
        memset(&d, 0, sizeof d);
        memcpy(d.name, "LESO_Z3", 7); /* mavlink_world.LESO_DEBUG_NAME */
        d.time_usec = (uint64_t)now;
        d.x = (float)v[0];
        d.y = (float)v[1];
        d.z = (float)v[2];
        return emit(app, TASR_MAV_TX_DEBUG_VECT, &d, now, used);
    }
    case TASR_TM_SYS_STATUS: {
        /* app.health -> mavlink_world.sys_status_from_health */
        const uint32_t *rc = app->rx.counters;
        int64_t dropped = tasr_mav_rx_dropped(&app->rx);
        int64_t total = rc[TASR_MAV_FRAMES_OK] + dropped;
        int64_t rate = 10000 * dropped / (total > 1 ? total : 1);
        int64_t can_dropped = tasr_can_rx_dropped(&app->can_rx) + app->can_rx.unknown_id;
        int64_t stale = 0;
        for (int in = 0; in < TASR_N_AGED; in++) {
            stale += app->counters.stale[in];
        }
        int imu_ok = input_ok(app, TASR_IN_YAW);
        int depth_ok = input_ok(app, TASR_IN_DEPTH);
        int fix_ok = input_ok(app, TASR_IN_FIX);
        int act_ok = app->heartbeats[TASR_NODE_ACT].has_last && !app->node_bad[TASR_NODE_ACT];
        const uint32_t control_bits = MAV_SYS_STATUS_SENSOR_YAW_POSITION |
                                      MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL |
                                      MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL;
        const uint32_t sensors = MAV_SYS_STATUS_SENSOR_3D_GYRO |
                                 MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE |
                                 MAV_SYS_STATUS_SENSOR_VISION_POSITION |
                                 MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
        mavlink_sys_status_t s;
        memset(&s, 0, sizeof s);
        s.onboard_control_sensors_present = sensors | control_bits;
        s.onboard_control_sensors_enabled = sensors | (is_control(app->state) ? control_bits : 0);
        s.onboard_control_sensors_health =
            (imu_ok ? MAV_SYS_STATUS_SENSOR_3D_GYRO : 0) |
            (depth_ok ? MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE : 0) |
            (fix_ok ? MAV_SYS_STATUS_SENSOR_VISION_POSITION : 0) |
            (act_ok ? MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS : 0) |
            (imu_ok && depth_ok && fix_ok ? control_bits : 0);
        s.load = 0;
        s.voltage_battery = UINT16_MAX_COUNT; /* not measured */
        s.current_battery = -1;
        s.battery_remaining = -1;
        s.drop_rate_comm = (uint16_t)(rate < 10000 ? rate : 10000);
        s.errors_comm = (uint16_t)(dropped < UINT16_MAX_COUNT ? dropped : UINT16_MAX_COUNT);
        s.errors_count1 =
            (uint16_t)(can_dropped < UINT16_MAX_COUNT ? can_dropped : UINT16_MAX_COUNT);
        s.errors_count2 = (uint16_t)(stale < UINT16_MAX_COUNT ? stale : UINT16_MAX_COUNT);
        s.errors_count3 = (uint16_t)(app->counters.saturated_ticks < UINT16_MAX_COUNT
                                         ? app->counters.saturated_ticks
                                         : UINT16_MAX_COUNT);
        s.errors_count4 = (uint16_t)(app->counters.failsafe_entries < UINT16_MAX_COUNT
                                         ? app->counters.failsafe_entries
                                         : UINT16_MAX_COUNT);
        return emit(app, TASR_MAV_TX_SYS_STATUS, &s, now, used);
    }
    default:
        return used;
    }
}

/* app._telemetry */
static void telemetry(tasr_app_t *app, int64_t now)
{
    const tasr_app_config_t *cfg = app->cfg;
    int64_t k = app->tick_index;
    int used = 0;
    for (int i = 0; i < cfg->n_telemetry; i++) {
        const tasr_tm_row_t *row = &cfg->telemetry[i];
        if (row->key == TASR_TM_COMMAND_ACK) {
            for (int a = 0; a < app->n_acks; a++) {
                const tasr_ack_t *ack = &app->acks[a];
                mavlink_command_ack_t m;
                memset(&m, 0, sizeof m);
                m.command = (uint16_t)ack->command;
                m.result = (uint8_t)ack->result;
                m.progress = 0;
                m.result_param2 = ack->param2;
                m.target_system = ack->sysid;
                m.target_component = ack->compid;
                used = emit(app, TASR_MAV_TX_COMMAND_ACK, &m, now, used);
            }
            app->n_acks = 0;
            continue;
        }
        if (row->event || k % row->period_ticks != row->phase_tick) {
            continue;
        }
        used = encode(app, row->key, now, used);
    }
    if (used > 0) {
        const tasr_hal_t *hal = app->hal;
        size_t sent = hal->uart_write(hal->ctx, app->tx_buf, (size_t)used);
        app->counters.uart_tx_dropped += used - (int64_t)sent;
    }
}

/* app._outputs */
static void outputs(tasr_app_t *app, int64_t now)
{
    const tasr_app_config_t *cfg = app->cfg;
    const tasr_hal_t *hal = app->hal;
    const tasr_app_report_t *rep = &app->report;
    for (unsigned ch = 0; ch < TASR_PWM_CHANNELS; ch++) {
        hal->pwm_write(hal->ctx, ch, app->pulses[ch]);
    }
    hal->pwm_push(hal->ctx);
    commands_t cmds;
    cmds.n = 0;
    for (int f = 0; f < TASR_CAN_PWM_FRAMES; f++) { /* CanTransmitter.pwm_frames */
        int64_t raw[4];
        for (int c = 0; c < cfg->pwm_n_channels[f]; c++) {
            raw[c] = app->pulses[cfg->pwm_channels[f][c]];
        }
        int i = cmds.n++;
        cmds.fid[i] = cfg->pwm_frame_ids[f];
        cmds.dlc[i] = (uint8_t)tasr_can_tx_frame(&app->can_tx, cmds.fid[i], raw, cmds.data[i]);
    }
    for (int i = 0; i < cmds.n; i++) {
        can_send(app, cmds.fid[i], cmds.data[i], cmds.dlc[i]);
    }
    if (cfg->send_tau_frame) {
        int64_t raw[3] = {0, 0, 0};
        if (rep->has_result) {
            double u = rep->applied[0] / (double)(1 << TASR_FORCE_FRAC);
            double w = rep->applied[1] / (double)(1 << TASR_FORCE_FRAC);
            double r = rep->applied[2] / (double)(1 << TASR_MOMENT_FRAC);
            raw[0] = sat_signed(py_round(u / cfg->tau_force_lsb_n), 15);
            raw[1] = sat_signed(py_round(w / cfg->tau_heave_lsb_n), 19);
            raw[2] = sat_signed(py_round(r / cfg->tau_moment_lsb_nm), 15);
        }
        int i = cmds.n++;
        cmds.fid[i] = cfg->tau_frame_id;
        cmds.dlc[i] = (uint8_t)tasr_can_tx_frame(&app->can_tx, cmds.fid[i], raw, cmds.data[i]);
        can_send(app, cmds.fid[i], cmds.data[i], cmds.dlc[i]);
    }
    /* the tick's actuator commands, authenticated: applied only when this verifies */
    int64_t auth[2];
    auth_raw(app, &cmds, now, auth);
    uint8_t data[TASR_CAN_MAX_DLC];
    int dlc = tasr_can_tx_frame(&app->can_tx, cfg->auth_frame_id, auth, data);
    can_send(app, cfg->auth_frame_id, data, dlc);
    if (app->tick_index % cfg->heartbeat_period_ticks == 0) {
        int64_t rx_errors = tasr_can_rx_dropped(&app->can_rx);
        int64_t hb[3] = {node_state_of[app->state], fault_flags(app),
                         rx_errors < UINT16_MAX_COUNT ? rx_errors : UINT16_MAX_COUNT};
        dlc = tasr_can_tx_frame(&app->can_tx, cfg->hb_frame_id, hb, data);
        can_send(app, cfg->hb_frame_id, data, dlc);
    }
    telemetry(app, now);
}

/* --- the tick ----------------------------------------------------------------------------- */

/* app._start_tick */
static void start_tick(tasr_app_t *app, int64_t now)
{
    if (!app->booted) {
        app->booted = 1;
        if (now > app->cfg->health.reset_after_us) { /* booted late in the run: a reset */
            app->origin_us = now;
            detect(app, TASR_CHECK_RESET, TASR_SUBJECT_STM32);
        }
    }
    int missed;
    int expired;
    tasr_tick_start_step(&app->cfg->health.timing, &app->timing, now, &missed, &expired);
    if (missed) {
        app->counters.overruns++;
        detect(app, TASR_CHECK_OVERRUN, TASR_SUBJECT_STM32);
    }
    if (expired) {
        detect(app, TASR_CHECK_WATCHDOG, TASR_SUBJECT_STM32);
    }
}

/* app._end_tick */
static void end_tick(tasr_app_t *app, int64_t start)
{
    int64_t end = micros(app->hal);
    if (tasr_tick_end_step(&app->cfg->health.timing, &app->timing, start, end)) {
        app->counters.overruns++;
        detect(app, TASR_CHECK_OVERRUN, TASR_SUBJECT_STM32);
    }
}

void tasr_app_store_signing_time(tasr_app_t *app, const tasr_hal_t *hal)
{
    if (hal->nv_write == 0) {
        return;
    }
    int64_t now = micros(hal);
    uint8_t rec[TASR_STORED_LEN];
    tasr_signing_encode_stored(tasr_signing_stored_value(&app->signing_clock, now), rec);
    hal->nv_write(hal->ctx, STORAGE_KEY, rec, sizeof rec);
    app->stored_us = now;
}

void tasr_app_start_rtc(tasr_app_t *app, int64_t rtc_at_zero, int64_t boot_us)
{
    tasr_signing_clock_start_rtc(&app->signing_clock, rtc_at_zero, boot_us);
}

void tasr_app_tick(tasr_app_t *app, const tasr_hal_t *hal)
{
    const tasr_app_config_t *cfg = app->cfg;
    tasr_app_report_t *rep = &app->report;
    app->hal = hal;
    int64_t now = micros(hal);
    memset(rep, 0, sizeof *rep);
    app->law_started = 0;
    start_tick(app, now);
    rep->uart_rx_bytes = drain_uart(app, now);
    rep->can_rx_frames = drain_can(app);
    prediction_t pred = judge_inputs(app, now);
    for (int i = 0; i < app->n_commands; i++) {
        command(app, &app->commands[i]);
    }
    app->n_commands = 0;
    int has[TASR_N_AGED];
    int64_t age[TASR_N_AGED];
    ages_of(app, now, has, age);
    app->counters.ticks++;
    watch_freshness(app, now, has, age);
    watch_nodes(app, now);
    if (app->state == TASR_STATE_BOOT) {
        clear_lost(app, has, age);
    }
    update_state(app, now);
    const tasr_reference_t *ref = current_reference(app, now);
    if (app->state == TASR_STATE_ARMED && has[0] && age[0] <= cfg->stale_us[0]) {
        app->state = TASR_STATE_TRACKING;
        start_law(app);
        pred.has = 0; /* a fresh law: no prediction yet */
    }
    if (is_control(app->state) && ref != 0 && app->control) {
        double m[7];
        int32_t gaps[3];
        measurement(app, &pred, m, gaps);
        int degraded = app->state == TASR_STATE_DEGRADED && app->has_hold;
        tasr_reference_t law_ref = *ref;
        if (degraded) { /* app.hold_reference: stay at (x, y), depth and heading held */
            double theta = app->lost[TASR_IN_YAW] && pred.has ? pred.theta : app->hold[1];
            memset(&law_ref, 0, sizeof law_ref);
            law_ref.t_us = now;
            law_ref.x = m[0];
            law_ref.y = m[1];
            law_ref.z = app->hold[0];
            law_ref.theta = theta;
            rest_lost_channels(app);
        }
        law_tick(app, now, m, gaps, &law_ref);
        if (degraded) {
            rest_lost_channels(app);
        }
        if (rep->has_law_pulses) {
            memcpy(app->pulses, rep->pulses, sizeof app->pulses);
        } else {
            memcpy(app->pulses, cfg->failsafe_pulses, sizeof app->pulses);
        }
        const tasr_control_out_t *o = &rep->out;
        if (o->tau_u != o->tau_u_cmd || o->tau_w != o->tau_w_cmd || o->tau_r != o->tau_r_cmd) {
            app->counters.saturated_ticks++;
        }
        app->has_meas_xy = 1;
        app->meas_xy[0] = m[0];
        app->meas_xy[1] = m[1];
        rep->has_measurement = 1;
        memcpy(rep->meas, m, sizeof rep->meas);
        memcpy(rep->gaps, gaps, sizeof rep->gaps);
        rep->has_reference = 1;
        rep->reference = law_ref;
    } else {
        memcpy(app->pulses, cfg->failsafe_pulses, sizeof app->pulses);
        app->has_meas_xy = 0;
        if (ref != 0) {
            rep->has_reference = 1;
            rep->reference = *ref;
        }
    }
    outputs(app, now);
    end_tick(app, now);
    if (now - app->stored_us >= cfg->nv_write_period_us) {
        tasr_app_store_signing_time(app, hal);
    }
    app->tick_index++;
    rep->t_us = now;
    rep->state = app->state;
    for (int in = 0; in < TASR_N_INPUTS; in++) {
        rep->has_age[in] = has[in];
        rep->age_us[in] = has[in] ? age[in] : 0;
    }
    rep->law_started = app->law_started;
    memcpy(rep->pulses, app->pulses, sizeof rep->pulses);
    /* this tick's detections, with those reported since the last tick ended */
    rep->n_detections = app->n_tick_detections;
    memcpy(rep->detections, app->tick_detections,
           sizeof rep->detections[0] * (size_t)app->n_tick_detections);
    app->n_tick_detections = 0;
    app->hal = 0;
}

int tasr_app_init(tasr_app_t *app, const tasr_app_config_t *cfg, const tasr_hal_t *hal)
{
    memset(app, 0, sizeof *app);
    app->cfg = cfg;
    app->hal = hal;
    /* signing time: the RTC, never behind the timestamp kept in the persistent storage */
    int64_t boot_us = micros(hal);
    int64_t stored;
    int has_stored = 0;
    if (hal->nv_read != 0) {
        uint8_t rec[64];
        int len = hal->nv_read(hal->ctx, STORAGE_KEY, rec, sizeof rec);
        has_stored = len >= 0 && tasr_signing_decode_stored(rec, len, &stored);
    }
    tasr_signing_clock_init(&app->signing_clock, cfg->session_start, has_stored ? &stored : 0,
                            boot_us);
    app->stored_us = boot_us;
    tasr_mav_rx_t *rx = &app->rx;
    rx->has_key = cfg->signing;
    memcpy(rx->key, cfg->signing_key, TASR_MAV_KEY_LEN);
    rx->require_signed = cfg->rx_require_signed;
    rx->has_future_window = 1;
    rx->future_window = cfg->future_window;
    rx->limits = cfg->limits;
    rx->system_id = 1;    /* mavlink_codec.STM32_SYSTEM_ID */
    rx->component_id = 1; /* MAV_COMP_ID_AUTOPILOT1 */
    rx->clock = &app->signing_clock;
    rx->on_drop = on_uart_drop;
    rx->ctx = app;
    tasr_mav_rx_reset(rx);
    tasr_mav_tx_t *tx = &app->tx;
    tasr_mav_tx_reset(tx, cfg->signing ? cfg->signing_key : 0, (uint8_t)cfg->signing_link_id);
    tx->system_id = 1;
    tx->component_id = 1;
    tx->has_signing = cfg->signing;
    tx->signed_messages = cfg->signing ? cfg->tx_signed : 0;
    tx->clock = &app->signing_clock;
    uint32_t ids[TASR_CAN_MAX_RX_IDS];
    uint32_t masks[TASR_CAN_MAX_RX_IDS];
    for (int i = 0; i < cfg->n_can_rx; i++) {
        ids[i] = cfg->can_rx[i].frame_id;
        masks[i] = 0x7FF; /* exact match of an 11-bit id */
    }
    /* the hardware filter banks: exact matches, in frame-id order */
    for (int i = 1; i < cfg->n_can_rx; i++) {
        for (int j = i; j > 0 && ids[j - 1] > ids[j]; j--) {
            uint32_t t = ids[j];
            ids[j] = ids[j - 1];
            ids[j - 1] = t;
        }
    }
    if (hal->can_set_filters != 0) {
        hal->can_set_filters(hal->ctx, ids, masks, (size_t)cfg->n_can_rx);
    }
    for (int i = 0; i < cfg->n_can_rx; i++) {
        ids[i] = cfg->can_rx[i].frame_id;
    }
    if (tasr_can_rx_init(&app->can_rx, ids, cfg->n_can_rx) != 0) {
        return -1;
    }
    app->can_rx.on_drop = on_can_drop;
    app->can_rx.ctx = app;
    tasr_can_tx_init(&app->can_tx);
    cold_start(app);
    app->hal = 0;
    return 0;
}
