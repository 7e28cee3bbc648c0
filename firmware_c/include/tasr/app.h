/* The STM32 firmware application: one 20 ms tick, talking to the world only through the HAL.
 *
 * The C twin of firmware_py/stm32/app.py, which is the specification (its docstring and
 * docs/firmware_app.md give every transition; the functions here carry the names of the
 * methods they port). Per tick, tasr_app_tick(app, hal):
 *
 *   1. the tick's timing: a tick missed, the independent watchdog;
 *   2. drain the UART (MAVLink 2: reference stream, position fix, heartbeat, COMMAND_LONG)
 *      and the CAN receive FIFO (IMU yaw, depth, node heartbeats), every bad frame
 *      dropped and counted by the link's receivers;
 *   3. judge every new sample (health.h) against the observer's prediction;
 *   4. commands, freshness, the nodes' heartbeats, the state machine
 *
 *        BOOT --arm--> ARMED --reference fresh--> TRACKING --sensor lost--> DEGRADED
 *          ^                                         |                           |
 *          +---------- disarm ---- FAILSAFE <---- reference / actuators / depth lost
 *
 *   5. in TRACKING the control law (the fixed-point law, or the full chain with the
 *      allocation and PWM map), in DEGRADED the law holding depth and heading, otherwise
 *      the failsafe pulses;
 *   6. outputs: the 18 PWM channels, the PWM frames on CAN with their PWM_AUTH, the
 *      STM32 heartbeat, the MAVLink telemetry of the schedule.
 *
 * Everything the app keeps is in tasr_app_t (static RAM on the board). The control law,
 * the allocation and the PWM map are integer-only; the app's edge keeps the float
 * conversions app.py makes of the wire's float32 fields (a reference's u_ref = hypot of
 * its velocity, the observer's predicted fix, the telemetry's estimates) in double,
 * operation for operation, so that every byte it sends is the Python firmware's.
 */
#ifndef TASR_APP_H
#define TASR_APP_H

#include <stdint.h>

#include "tasr/can_link.h"
#include "tasr/chain.h"
#include "tasr/hal.h"
#include "tasr/health.h"
#include "tasr/mavlink_link.h"
#include "tasr/signing_time.h"

#define TASR_N_INPUTS 4        /* reference, fix, yaw, depth (app.INPUTS: a report's ages) */
#define TASR_N_AGED 5          /* and the DVL's velocity (app.AGED_INPUTS) */
#define TASR_N_NODES 5         /* act, imu, depth_node, dvl_node, jetson: the heartbeats */
#define TASR_MAX_VALUES 2      /* value signals of one sensor frame (Yaw, YawRate) */
#define TASR_MAX_TELEMETRY 16  /* rows of the telemetry schedule */
#define TASR_MAX_DETECTIONS (TASR_N_CHECKS * TASR_N_SUBJECTS) /* one onset per pair a tick */
#define TASR_APP_TX_BUF (TASR_MAV_RX_MAX_RECORDS * 48 + 1024) /* [B] one tick's telemetry */

enum {
    TASR_IN_REFERENCE = 0,
    TASR_IN_FIX = 1,
    TASR_IN_YAW = 2,
    TASR_IN_DEPTH = 3,
    TASR_IN_VELOCITY = 4 /* the DVL: the BSC baseline's velocity feedback only */
};
enum {
    TASR_NODE_ACT = 0,
    TASR_NODE_IMU = 1,
    TASR_NODE_DEPTH = 2,
    TASR_NODE_DVL = 3,
    TASR_NODE_JETSON = 4
};

/* What each accepted CAN message is to the app (app.CAN_RX_MESSAGES). */
typedef enum {
    TASR_CAN_ROLE_YAW = 0,       /* IMU_YAW: the yaw sample, with its yaw rate */
    TASR_CAN_ROLE_DEPTH = 1,     /* DEPTH: the depth sample */
    TASR_CAN_ROLE_VELOCITY = 2,  /* DVL_VEL: the surge and heave velocity sample */
    TASR_CAN_ROLE_HEARTBEAT = 3  /* a node's heartbeat (node: which) */
} tasr_can_role_t;

/* The telemetry schedule's keys (protocols.budget). */
typedef enum {
    TASR_TM_COMMAND_ACK = 0,
    TASR_TM_HEARTBEAT,
    TASR_TM_ATTITUDE,
    TASR_TM_LOCAL_POSITION,
    TASR_TM_SERVO_PORT0,
    TASR_TM_SERVO_PORT1,
    TASR_TM_LESO_DEBUG,
    TASR_TM_SYS_STATUS
} tasr_tm_key_t;

typedef struct {
    int32_t key;          /* tasr_tm_key_t */
    int32_t event;        /* sent when it happens (COMMAND_ACK), not by the period */
    int32_t period_ticks; /* sent in ticks k with k % period == phase */
    int32_t phase_tick;
} tasr_tm_row_t;

/* One accepted CAN message of the app. */
typedef struct {
    uint32_t frame_id;
    int32_t role;    /* tasr_can_role_t */
    int32_t node;    /* TASR_NODE_* of a heartbeat */
    int32_t subject; /* tasr_subject_t its refusals are reported on (CAN_SUBJECT) */
    int32_t n_values; /* value signals of a sensor frame (app.SENSOR_FRAMES) */
    /* payload index of each value signal (Yaw, YawRate; Depth; Surge, Heave), of State */
    int32_t value_index[TASR_MAX_VALUES];
    int32_t flags_index; /* payload index of FaultFlags (heartbeats) */
    /* per value signal, the raw values that mean "no reading" (its type's extremes) */
    int64_t markers[TASR_MAX_VALUES][2];
} tasr_can_rx_entry_t;

/* The firmware's configuration (app.AppConfig and the module constants of app.py; flash
 * constants on the board, filled by the binding from the Python records). */
typedef struct {
    int64_t stale_us[TASR_N_INPUTS];    /* [us] older: counted stale */
    int64_t failsafe_us[TASR_N_INPUTS]; /* [us] older: lost */
    int64_t velocity_stale_us;          /* [us] the DVL's, as the other CAN inputs' */
    int64_t velocity_failsafe_us;
    int32_t velocity_required; /* the law runs on measured velocities (BSC): DVL and IMU */
    int64_t boot_grace_us;              /* [us] inputs missing at boot are not stale before */
    int32_t n_telemetry;
    tasr_tm_row_t telemetry[TASR_MAX_TELEMETRY];
    int32_t signing; /* MAVLink signing on */
    uint8_t signing_key[TASR_MAV_KEY_LEN];
    int32_t signing_link_id;
    uint32_t rx_require_signed; /* bit per tasr_mav_rx_msg_t */
    uint32_t tx_signed;         /* bit per tasr_mav_tx_msg_t */
    int64_t future_window;      /* [10 us] a signed frame this far ahead is refused */
    tasr_mav_limits_t limits;
    int32_t send_tau_frame; /* ideal-actuator rehearsal: TAU_ACHIEVED every tick */
    tasr_health_params_t health;
    int64_t session_start; /* [10 us since 2015-01-01] the RTC at t = 0 */
    uint8_t pwm_key[TASR_CAN_KEY_LEN];
    double yaw_lsb_rad;       /* [rad] IMU_YAW.Yaw raw unit */
    double yaw_rate_lsb_rad_s; /* [rad/s] IMU_YAW.YawRate raw unit */
    double depth_lsb_m;       /* [m] DEPTH.Depth raw unit */
    double velocity_lsb_m_s;  /* [m/s] DVL_VEL.Surge and Heave raw unit */
    double mm_per_m;          /* [mm/m] positions are judged in mm */
    double tau_force_lsb_n;   /* [N] TAU_ACHIEVED.TauU raw unit */
    double tau_heave_lsb_n;   /* [N] TauW */
    double tau_moment_lsb_nm; /* [N m] TauR */
    int64_t nv_write_period_us;     /* [us] the signing time is stored this often */
    int32_t heartbeat_period_ticks; /* STM32_HB every this many ticks */
    int32_t n_can_rx;
    tasr_can_rx_entry_t can_rx[TASR_CAN_MAX_RX_IDS];
    uint32_t pwm_frame_ids[TASR_CAN_PWM_FRAMES];
    int32_t pwm_n_channels[TASR_CAN_PWM_FRAMES];
    int32_t pwm_channels[TASR_CAN_PWM_FRAMES][4];
    uint32_t tau_frame_id;
    uint32_t auth_frame_id;
    uint32_t hb_frame_id;
    int32_t n_authenticated;
    uint32_t authenticated_ids[TASR_CAN_MAX_TX_IDS];
    uint16_t auth_data_id;
    uint16_t failsafe_pulses[TASR_PWM_CHANNELS];
    int32_t full_chain; /* actuators = full: allocation and PWM map after the law */
    tasr_chain_params_t chain;
} tasr_app_config_t;

/* app.AppCounters (the per-message telemetry saturation is in the encoder). */
typedef struct {
    int64_t ticks;
    int64_t stale[TASR_N_AGED];
    int64_t failsafe_entries;
    int64_t degraded_entries;
    int64_t arm_refused;
    int64_t commands;
    int64_t saturated_ticks;
    int64_t uart_tx_dropped;
    int64_t can_tx_dropped;
    int64_t refused[TASR_N_AGED];
    int64_t overruns;
    int64_t watchdog_resets;
    int64_t detections;
} tasr_app_counters_t;

typedef struct {
    int64_t t_us;
    int32_t check;   /* tasr_check_t */
    int32_t subject; /* tasr_subject_t */
    int32_t state;   /* tasr_state_t after the reaction */
} tasr_detection_t;

/* A Reference (firmware_py.signals), SI units, world frame. */
typedef struct {
    int64_t t_us;
    double x, y, z, vx, vy, vz, ax, ay, az, theta, u, r, w, u_dot, r_dot, w_dot;
} tasr_reference_t;

/* What one tick saw and did (app.TickReport; recorded, never read by the firmware). */
typedef struct {
    int64_t t_us;
    int32_t state;
    int32_t has_age[TASR_N_INPUTS];
    int64_t age_us[TASR_N_INPUTS];
    int32_t has_measurement;
    double meas[7]; /* x, y, z [m], yaw [rad], u [m/s], r [rad/s], w [m/s] (t_us: the tick's) */
    int32_t gaps[3]; /* [ticks] surge, yaw, heave: missed ticks before this sample */
    int32_t has_reference;
    tasr_reference_t reference; /* the reference the law was given */
    int32_t has_result;
    int32_t law_started; /* a fresh law started this tick (TRACKING entered) */
    tasr_control_out_t out;
    int32_t applied[3];       /* the tau applied (Q8.23, Q8.23, Q3.28) */
    int32_t has_law_pulses;   /* the law drove the PWM (full chain) */
    uint16_t pulses[TASR_PWM_CHANNELS];
    tasr_branch_state_t branch_before; /* the chain's reversal hold, before and after */
    tasr_branch_state_t branch_after;
    uint32_t chain_counters[TASR_CHAIN_N_COUNTERS];
    uint32_t allocation_reduced_ticks;
    int64_t uart_rx_bytes;
    int64_t can_rx_frames;
    int32_t n_detections;
    tasr_detection_t detections[TASR_MAX_DETECTIONS];
} tasr_app_report_t;

/* The newest sample of an input drained this tick (app._Pending). */
typedef struct {
    int32_t has;
    int64_t t_us;
    int32_t has_value; /* 0: refused by the decoder, check says why */
    int32_t dim;
    int64_t value[TASR_SAMPLE_MAX_DIM];
    int32_t check;
    int32_t has_fix;
    double fix[3]; /* the fix as it came [m] */
    int64_t rate;  /* [raw] the IMU sample's yaw rate */
} tasr_pending_t;

typedef struct {
    int64_t command;
    int32_t result;
    uint8_t sysid;
    uint8_t compid;
    int32_t param2;
} tasr_ack_t;

typedef struct {
    uint16_t command;
    float param1;
    float param2;
    uint8_t sysid;
    uint8_t compid;
} tasr_command_t;

typedef struct {
    const tasr_app_config_t *cfg;
    /* the links: kept over a watchdog reset (app.py builds them once) */
    tasr_signing_clock_t signing_clock;
    tasr_mav_rx_t rx;
    tasr_mav_tx_t tx;
    tasr_can_rx_t can_rx;
    tasr_can_tx_t can_tx;
    uint32_t range_drops[TASR_CAN_MAX_RX_IDS]; /* out-of-range drops of each id seen */
    int64_t stored_us;                         /* [us] when the signing time was stored */
    tasr_app_counters_t counters;
    int32_t seen_has[TASR_N_CHECKS][TASR_N_SUBJECTS];
    int64_t seen[TASR_N_CHECKS][TASR_N_SUBJECTS]; /* the tick each pair last fired */
    tasr_timing_state_t timing;
    int32_t booted;
    int64_t origin_us; /* [us] the boot the grace periods count from */
    int64_t tick_index;
    const tasr_hal_t *hal; /* during a tick: the HAL its handlers use */
    /* RAM after a cold start (app._cold_start) */
    int32_t state;
    int32_t control; /* a law is running (app.control is not None) */
    tasr_chain_state_t law; /* its state: the law's, the chain's counters and hold */
    int32_t law_started;
    uint16_t pulses[TASR_PWM_CHANNELS];
    int32_t n_acks;
    tasr_ack_t acks[TASR_MAV_RX_MAX_RECORDS];
    int32_t n_commands;
    tasr_command_t commands[TASR_MAV_RX_MAX_RECORDS];
    int32_t n_refs;
    tasr_reference_t refs[2]; /* up to two: the Jetson sends one tick ahead */
    int32_t has_fix;
    double fix[2];
    int32_t has_fix_z;
    double fix_z;
    int64_t fix_us;
    int32_t has_yaw;
    double yaw;
    double yaw_rate; /* [rad/s] r of the last accepted IMU sample */
    int64_t yaw_us;
    int32_t has_z;
    double z;
    int64_t z_us;
    int32_t has_vel;
    double vel[2]; /* [m/s] the DVL's u, w (w up) */
    int64_t vel_us;
    tasr_sample_state_t samples[TASR_N_AGED];
    tasr_stuck_state_t stuck[TASR_N_INPUTS]; /* fix, yaw, depth (reference unused) */
    tasr_agree_state_t depth_fix;
    int32_t lost[TASR_N_AGED]; /* fix, yaw, depth, velocity (reference: ref_lost) */
    int32_t ref_lost;
    tasr_heartbeat_state_t heartbeats[TASR_N_NODES];
    int32_t node_bad[TASR_N_NODES];
    int32_t has_hold;
    double hold[2]; /* DEGRADED: z [m], theta [rad] held */
    tasr_pending_t pending[TASR_N_AGED];
    int32_t accepted[TASR_N_AGED];
    /* [ticks] surge, yaw, heave: the run of ticks fed the observer's prediction */
    int32_t missed[3];
    int32_t has_meas_xy;
    double meas_xy[2];
    /* the detections since the last tick ended (app._tick_detections) */
    int32_t n_tick_detections;
    tasr_detection_t tick_detections[TASR_MAX_DETECTIONS];
    /* the last tick */
    tasr_app_report_t report;
    uint8_t tx_buf[TASR_APP_TX_BUF];
} tasr_app_t;

/* Boot the firmware on hal (app.FirmwareApp.__init__): reads the clock and the signing
 * time's storage record, configures the CAN filters. Returns 0, or -1 for a configuration
 * the app cannot take (a CAN message not in the DBC). */
int tasr_app_init(tasr_app_t *app, const tasr_app_config_t *cfg, const tasr_hal_t *hal);

/* One 20 ms control tick (app.FirmwareApp.tick); app->report says what it did. */
void tasr_app_tick(tasr_app_t *app, const tasr_hal_t *hal);

/* Report that check fired for subject now and apply its reaction (FirmwareApp.detect);
 * returns 1 when a detection was recorded (a new onset). */
int tasr_app_detect(tasr_app_t *app, const tasr_hal_t *hal, int check, int subject);

/* Store the signing time (FirmwareApp.store_signing_time; also the orderly shutdown). */
void tasr_app_store_signing_time(tasr_app_t *app, const tasr_hal_t *hal);

/* The RTC learnt after boot (a real-time run's common start): SigningClock.start_rtc. */
void tasr_app_start_rtc(tasr_app_t *app, int64_t rtc_at_zero, int64_t boot_us);

#endif /* TASR_APP_H */
