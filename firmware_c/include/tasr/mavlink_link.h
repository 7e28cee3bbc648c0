/* The STM32's MAVLink 2 link to the Jetson: a counting receiver with the project's
 * signing rules, and a signed encoder of its telemetry.
 *
 * The C twin of protocols/mavlink_codec.py (MavlinkReceiver with stm32_receiver's
 * configuration, MavlinkEncoder with stm32_encoder's), on mavgen's generated C library
 * (common dialect, MAVLink 2): its CRC, CRC_EXTRA table, message decoders, packers and
 * SHA-256 signing. The framer is the project's own, as in Python: it finds frame starts
 * itself (resyncing one byte after a failed candidate), checks the CRC, verifies the
 * signature BEFORE it touches the stream's timestamp, and never lets one frame hide
 * another (mavlink_codec.py's docstring gives the reasons). No I/O: bytes in, records out.
 */
#ifndef TASR_MAVLINK_LINK_H
#define TASR_MAVLINK_LINK_H

#include <stdint.h>

#include "common/mavlink.h"
#include "tasr/signing_time.h"

#define TASR_MAV_HEADER_LEN 10
#define TASR_MAV_CRC_LEN 2
#define TASR_MAV_SIGNATURE_LEN 13
#define TASR_MAV_MAX_FRAME (TASR_MAV_HEADER_LEN + 255 + TASR_MAV_CRC_LEN + TASR_MAV_SIGNATURE_LEN)
#define TASR_MAV_READ_MAX 4096 /* [B] one UART read (hal.SerialPort.read's default) */
#define TASR_MAV_RX_BUF (TASR_MAV_READ_MAX + TASR_MAV_MAX_FRAME) /* a read + a partial frame */
/* the most frames one read completes: 13 B is the shortest (1-byte payload, unsigned) */
#define TASR_MAV_RX_MAX_RECORDS (TASR_MAV_RX_BUF / 13 + 1)
#define TASR_MAV_KEY_LEN 32
#define TASR_MAV_STREAMS 16 /* signing streams (link, system, component) remembered */
#define TASR_MAV_SEQ_SOURCES 16 /* (system, component) pairs whose sequence is followed */
#define TASR_MAV_NEW_STREAM_WINDOW 6000000 /* [10 us] a new stream may start <= 60 s behind */

/* The messages of the Jetson -> STM32 direction (mavlink_codec.LINK_MESSAGES). */
typedef enum {
    TASR_MAV_RX_HEARTBEAT = 0,
    TASR_MAV_RX_SET_POSITION_TARGET,
    TASR_MAV_RX_VISION_POSITION,
    TASR_MAV_RX_COMMAND_LONG,
    TASR_MAV_N_RX
} tasr_mav_rx_msg_t;

/* Drop kinds: the counters of mavlink_codec.MavlinkRxCounters, in field order. */
typedef enum {
    TASR_MAV_FRAMES_OK = 0,
    TASR_MAV_BYTES_SKIPPED,
    TASR_MAV_CRC_ERROR,
    TASR_MAV_UNKNOWN_ID,
    TASR_MAV_BAD_LENGTH,
    TASR_MAV_BAD_FLAGS,
    TASR_MAV_UNSIGNED,
    TASR_MAV_BAD_SIGNATURE,
    TASR_MAV_REPLAYED,
    TASR_MAV_FUTURE,
    TASR_MAV_OVERLAP,
    TASR_MAV_NON_FINITE,
    TASR_MAV_OUT_OF_RANGE,
    TASR_MAV_WRONG_TARGET,
    TASR_MAV_SEQ_LOST,
    TASR_MAV_N_COUNTERS
} tasr_mav_counter_t;

/* The fields the receiver checks (mavlink_messages.FieldLimits). */
typedef struct {
    double position_m;     /* [m] |x|, |y|, |z| */
    double velocity_m_s;   /* [m/s] */
    double accel_m_s2;     /* [m/s^2] */
    double yaw_rad;        /* [rad] the reference's (continuous) yaw */
    double yaw_rate_rad_s; /* [rad/s] */
} tasr_mav_limits_t;

/* One accepted frame, decoded (the fields the app reads; NED, MAVLink units). */
typedef struct {
    int32_t msg; /* tasr_mav_rx_msg_t */
    uint8_t sysid;
    uint8_t compid;
    int16_t frame_at;  /* where the frame was in the buffer during the feed */
    int16_t frame_len; /* [B] */
    union {
        struct { /* SET_POSITION_TARGET_LOCAL_NED */
            uint32_t time_boot_ms;
            float x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate;
        } ref;
        struct { /* VISION_POSITION_ESTIMATE */
            uint64_t usec;
            float x, y, z;
        } fix;
        struct { /* COMMAND_LONG */
            uint16_t command;
            float param1, param2;
        } cmd;
    } u;
} tasr_mav_record_t;

/* Called with (kind, message or -1) of every counted drop, as it is counted. */
typedef void (*tasr_mav_drop_fn)(void *ctx, int kind, int msg);
/* Called with every accepted frame at the end of a feed (the receiver's listeners). */
typedef void (*tasr_mav_frame_fn)(void *ctx, const uint8_t *frame, int len);

typedef struct {
    /* configuration */
    int32_t has_key;
    uint8_t key[TASR_MAV_KEY_LEN];
    uint32_t require_signed; /* bit per tasr_mav_rx_msg_t */
    int32_t has_future_window;
    int64_t future_window; /* [10 us] */
    tasr_mav_limits_t limits;
    uint8_t system_id;    /* this node's (targets are checked against it) */
    uint8_t component_id;
    tasr_signing_clock_t *clock; /* the node's signing clock (shared with its encoder) */
    tasr_mav_drop_fn on_drop;
    tasr_mav_frame_fn on_frame;
    void *ctx;
    /* state */
    int64_t boot;      /* [10 us] signed before this is signed before this boot */
    int64_t now;       /* [10 us] newest verified timestamp (or the boot's) */
    int32_t has_clock_now;
    int64_t clock_now; /* [10 us] the node's clock during a feed */
    int32_t n_streams;
    struct {
        uint8_t link_id, sysid, compid;
        int64_t stamp;
    } streams[TASR_MAV_STREAMS];
    int32_t n_seq;
    struct {
        uint8_t sysid, compid, seq;
    } seqs[TASR_MAV_SEQ_SOURCES];
    uint8_t buf[TASR_MAV_RX_BUF];
    int32_t n;
    int32_t bad_until;    /* buffer index before which failed candidates are not recounted */
    int32_t inside_until; /* buffer index before which a frame was already accepted */
    int32_t overlap_counted;
    int32_t verified; /* the candidate's signature verified */
    uint32_t counters[TASR_MAV_N_COUNTERS];
    /* the frames the last feed accepted */
    int32_t n_records;
    tasr_mav_record_t records[TASR_MAV_RX_MAX_RECORDS];
} tasr_mav_rx_t;

/* Boot the receiver: its state from scratch; the configuration fields must be set. */
void tasr_mav_rx_reset(tasr_mav_rx_t *rx);

/* Take the next chunk of bytes received by t_us; rx->records holds the frames it
 * completed that passed every check (mavlink_codec.MavlinkReceiver.feed). */
void tasr_mav_rx_feed(tasr_mav_rx_t *rx, const uint8_t *data, int len, int64_t t_us);

/* Frames dropped, all kinds (MavlinkRxCounters.dropped). */
uint32_t tasr_mav_rx_dropped(const tasr_mav_rx_t *rx);

/* The STM32 -> Jetson telemetry encoder (mavlink_codec.MavlinkEncoder, saturating). */
typedef enum {
    TASR_MAV_TX_HEARTBEAT = 0,
    TASR_MAV_TX_ATTITUDE,
    TASR_MAV_TX_LOCAL_POSITION,
    TASR_MAV_TX_SERVO_OUTPUT_RAW,
    TASR_MAV_TX_SYS_STATUS,
    TASR_MAV_TX_DEBUG_VECT,
    TASR_MAV_TX_COMMAND_ACK,
    TASR_MAV_N_TX
} tasr_mav_tx_msg_t;

typedef struct {
    uint8_t system_id;
    uint8_t component_id;
    int32_t has_signing;
    uint32_t signed_messages; /* bit per tasr_mav_tx_msg_t */
    tasr_signing_clock_t *clock;
    mavlink_signing_t signing;
    mavlink_status_t status; /* the sequence number, the signing block */
    /* float fields saturated at their limits, per message, and the order each first was */
    uint32_t saturated[TASR_MAV_N_TX];
    int32_t saturated_order[TASR_MAV_N_TX];
    int32_t n_saturated_kinds;
} tasr_mav_tx_t;

void tasr_mav_tx_reset(tasr_mav_tx_t *tx, const uint8_t key[TASR_MAV_KEY_LEN], uint8_t link_id);

/* Encode one frame of message msg (its mavgen struct) sent at t_us into out (at least
 * TASR_MAV_MAX_FRAME bytes); returns its length. Signed when the policy signs msg. */
int tasr_mav_tx_encode(tasr_mav_tx_t *tx, tasr_mav_tx_msg_t msg, const void *payload,
                       int64_t t_us, uint8_t *out);

/* Count one saturated record of msg (the encoder's ``saturated`` dict, in first order). */
void tasr_mav_tx_count_saturated(tasr_mav_tx_t *tx, tasr_mav_tx_msg_t msg);

#endif /* TASR_MAVLINK_LINK_H */
