/* Health checks of the STM32 firmware: integer step functions on explicit state.
 *
 * The C twin of firmware_py/stm32/health.py, which is the specification (every threshold,
 * its unit and the reason for its value are there). Each check is one function on
 * integers in the sensors' raw units (the DBC's LSBs, positions in mm): a sample that is
 * not a number, out of range, faster than the robot can move or too far from the
 * observer's prediction is refused; a frozen value, two sources that disagree, a silent
 * or faulty node, a late tick are faults. Distances are compared squared in int64.
 */
#ifndef TASR_HEALTH_H
#define TASR_HEALTH_H

#include <stdint.h>

#define TASR_SAMPLE_MAX_DIM 3 /* the reference's x, y, z [mm] */

/* The checks a detection names, in the order of health.CHECKS. */
typedef enum {
    TASR_CHECK_NONE = -1, /* accepted */
    TASR_CHECK_NAN = 0,
    TASR_CHECK_RANGE,
    TASR_CHECK_RATE,
    TASR_CHECK_INNOVATION,
    TASR_CHECK_STUCK,
    TASR_CHECK_FUTURE,
    TASR_CHECK_CROSS_CHECK,
    TASR_CHECK_STALE,
    TASR_CHECK_HEARTBEAT,
    TASR_CHECK_OVERRUN,
    TASR_CHECK_WATCHDOG,
    TASR_CHECK_RESET,
    TASR_CHECK_LOST,
    TASR_CHECK_CLEARED,
    TASR_CHECK_AUTH,
    TASR_CHECK_REPLAY,
    TASR_CHECK_COUNTER,
    TASR_CHECK_FILTER,
    TASR_N_CHECKS
} tasr_check_t;

/* What a detection is about, in the order of health.SUBJECTS. */
typedef enum {
    TASR_SUBJECT_FIX = 0,
    TASR_SUBJECT_YAW,
    TASR_SUBJECT_DEPTH,
    TASR_SUBJECT_REFERENCE,
    TASR_SUBJECT_ACT,
    TASR_SUBJECT_IMU,
    TASR_SUBJECT_DEPTH_NODE,
    TASR_SUBJECT_JETSON,
    TASR_SUBJECT_STM32,
    TASR_SUBJECT_VELOCITY, /* the DVL's surge and heave velocity */
    TASR_SUBJECT_DVL_NODE,
    TASR_N_SUBJECTS
} tasr_subject_t;

/* Firmware states (health.State). */
typedef enum {
    TASR_STATE_BOOT = 0,
    TASR_STATE_ARMED = 1,
    TASR_STATE_TRACKING = 2,
    TASR_STATE_FAILSAFE = 3,
    TASR_STATE_DEGRADED = 4
} tasr_state_t;

extern const char *const tasr_check_names[TASR_N_CHECKS];
extern const char *const tasr_subject_names[TASR_N_SUBJECTS];

/* Plausibility and innovation gate of one input, in its raw unit (health.SampleLimits). */
typedef struct {
    int64_t raw_min;    /* [raw] lowest value the sensor reports */
    int64_t raw_max;    /* [raw] highest value the sensor reports */
    int64_t rate_per_s; /* [raw/s] fastest change of the true value */
    int64_t noise;      /* [raw] noise allowance of two samples in the rate check */
    int64_t gate;       /* [raw] largest |sample - prediction| accepted */
    int64_t future_us;  /* [us] how far a timestamp may lie ahead of the tick */
    int64_t modulus;    /* [raw] the value wraps with this period, 0: it does not */
} tasr_sample_limits_t;

/* What one input's checks remember (health.SampleState). */
typedef struct {
    int32_t has_last;                  /* a sample was accepted */
    int32_t dim;                       /* components of the last accepted sample */
    int64_t last[TASR_SAMPLE_MAX_DIM]; /* [raw] the last accepted sample */
    int64_t last_us;                   /* [us] its timestamp */
    uint32_t refused_run;              /* consecutive refused samples */
    uint32_t accepted_run;             /* consecutive accepted samples */
    uint32_t refused;                  /* refused samples since boot */
} tasr_sample_state_t;

/* When a value that does not change is a stuck sensor (health.StuckLimits). */
typedef struct {
    int64_t repeats;  /* consecutive samples equal to the one before */
    int64_t expected; /* [raw] change the reference asked for over them */
} tasr_stuck_limits_t;

typedef struct {
    int32_t has_previous;
    int32_t dim;
    int64_t previous[TASR_SAMPLE_MAX_DIM]; /* [raw] */
    int64_t repeats;
    int64_t expected; /* [raw], saturated at INT32_MAX */
} tasr_stuck_state_t;

/* Two measurements of one quantity (health.AgreeLimits). */
typedef struct {
    int64_t tolerance; /* [raw] largest |a - b| of healthy sources */
    int64_t samples;   /* consecutive disagreeing samples that make a fault */
} tasr_agree_limits_t;

typedef struct {
    int64_t run;
} tasr_agree_state_t;

/* The newest heartbeat of one node (health.HeartbeatState). */
typedef struct {
    int32_t has_last;
    int64_t last_us;    /* [us] when it arrived */
    int32_t node_state; /* its State signal */
    int32_t fault_flags;
    int64_t safe_run;   /* heartbeats in a row with State 2 */
} tasr_heartbeat_state_t;

/* Tick budget and the independent watchdog (health.TimingLimits). */
typedef struct {
    int64_t budget_us;   /* [us] longest tick, start to end */
    int64_t gap_us;      /* [us] longest interval between two tick starts */
    int64_t watchdog_us; /* [us] IWDG timeout */
} tasr_timing_limits_t;

typedef struct {
    int32_t has_start;
    int32_t has_kick;
    int64_t last_start_us;
    int64_t last_kick_us;
} tasr_timing_state_t;

/* Every threshold (health.HealthParams). */
typedef struct {
    tasr_sample_limits_t fix;
    tasr_sample_limits_t yaw;
    tasr_sample_limits_t depth;
    tasr_sample_limits_t velocity;
    tasr_sample_limits_t reference;
    tasr_stuck_limits_t yaw_stuck;
    tasr_stuck_limits_t depth_stuck;
    tasr_stuck_limits_t fix_stuck;
    tasr_agree_limits_t depth_fix;
    int64_t refused_run_lost;
    int64_t accepted_run_cleared;
    int64_t node_heartbeat_timeout_us;
    int64_t act_safe_heartbeats;
    int64_t jetson_heartbeat_timeout_us;
    tasr_timing_limits_t timing;
    int64_t reset_after_us;
} tasr_health_params_t;

#define TASR_NODE_OPERATIONAL 1
#define TASR_NODE_SAFE 2
#define TASR_NODE_FAULT 3
#define TASR_FAULT_FLAG_SENSOR 0x08

/* d wrapped to [-modulus/2, modulus/2) (unchanged when modulus = 0). */
int64_t tasr_wrap_raw(int64_t d, int64_t modulus);

/* The check that refuses value[0..dim) taken at t_us (value NULL: the sensor's invalid
 * marker), or TASR_CHECK_NONE: nan, future, range, rate, innovation (predicted may be
 * NULL), in that order (health.judge_sample). */
tasr_check_t tasr_judge_sample(const tasr_sample_limits_t *p, const tasr_sample_state_t *s,
                               const int64_t *value, int dim, int64_t t_us, int64_t now_us,
                               const int64_t *predicted);

/* Judge one new sample and count it (health.sample_step); *s is replaced. */
tasr_check_t tasr_sample_step(const tasr_sample_limits_t *p, tasr_sample_state_t *s,
                              const int64_t *value, int dim, int64_t t_us, int64_t now_us,
                              const int64_t *predicted);

/* A sample its decoder refused (health.refused_step). */
void tasr_refused_step(tasr_sample_state_t *s);

/* No new sample this tick (health.missed_step). */
void tasr_missed_step(tasr_sample_state_t *s);

/* One accepted sample; returns 1 when the value is stuck (health.stuck_step). */
int tasr_stuck_step(const tasr_stuck_limits_t *p, tasr_stuck_state_t *s, const int64_t *value,
                    int dim, int64_t expected);

/* One pair of samples; returns 1 when the sources disagree for good (health.agree_step). */
int tasr_agree_step(const tasr_agree_limits_t *p, tasr_agree_state_t *s, int64_t a, int64_t b);

void tasr_heartbeat_received(tasr_heartbeat_state_t *s, int64_t t_us, int32_t node_state,
                             int32_t flags);
int tasr_heartbeat_silent(const tasr_heartbeat_state_t *s, int64_t now_us, int64_t timeout_us,
                          int64_t since_us);
int tasr_heartbeat_faulty(const tasr_heartbeat_state_t *s, int64_t safe_heartbeats);

/* A tick starts at now_us: sets *missed and *expired (health.tick_start_step). */
void tasr_tick_start_step(const tasr_timing_limits_t *p, tasr_timing_state_t *s, int64_t now_us,
                          int *missed, int *expired);

/* The tick that started at start_us ends at end_us and kicks the watchdog: 1 when it
 * overran its budget (health.tick_end_step). */
int tasr_tick_end_step(const tasr_timing_limits_t *p, tasr_timing_state_t *s, int64_t start_us,
                       int64_t end_us);

#endif /* TASR_HEALTH_H */
