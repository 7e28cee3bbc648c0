/* The STM32's CAN link: E2E-protected frames (CRC-8 SAE J1850 + 4-bit counter), the
 * receive rules per id, and the authenticated actuator commands (PWM_AUTH, SecOC style).
 *
 * The C twin of protocols/can_codec.py (CanTransmitter, CanReceiver with the STM32's
 * acceptance list) and of protocols/secoc.py's PwmAuthenticator, on cantools' generated
 * pack/unpack and range checks (can_glue.h) and mavgen's SHA-256 (HMAC-SHA256 here). The
 * receiver's rules, in order: wrong DLC, CRC, a raw value outside the DBC's range, then the
 * counter against the last accepted frame of the id (a repeat, a second sender, an old frame
 * replayed), as can_codec.py's docstring explains. No I/O.
 */
#ifndef TASR_CAN_LINK_H
#define TASR_CAN_LINK_H

#include <stdint.h>

#include "tasr/can_glue.h"
#include "tasr/hal.h"
#include "tasr/signing_time.h"

#define TASR_CAN_MAX_RX_IDS 8  /* messages one node accepts */
#define TASR_CAN_MAX_TX_IDS 16 /* messages one node sends */
#define TASR_CAN_COUNTER_MOD 16
#define TASR_CAN_PWM_FRAMES 5   /* PWM_CMD_0..4 */
#define TASR_CAN_PWM_CHANNELS 18
#define TASR_CAN_KEY_LEN 32

/* can_codec.CanRxCounters, in field order. */
typedef enum {
    TASR_CAN_FRAMES_OK = 0,
    TASR_CAN_WRONG_DLC,
    TASR_CAN_CRC_ERROR,
    TASR_CAN_STALE_COUNTER,
    TASR_CAN_COUNTER_CONFLICT,
    TASR_CAN_REPLAYED,
    TASR_CAN_COUNTER_JUMPS,
    TASR_CAN_LOST_FRAMES,
    TASR_CAN_OUT_OF_RANGE,
    TASR_CAN_N_COUNTERS,
    /* refusals outside the per-id counters (the drop listener's other kinds) */
    TASR_CAN_FILTERED = TASR_CAN_N_COUNTERS,
    TASR_CAN_UNKNOWN_ID
} tasr_can_counter_t;

/* Called with (kind, accepted-id index or -1, timestamp) of every refused frame. */
typedef void (*tasr_can_drop_fn)(void *ctx, int kind, int index, int64_t t_us);
/* Called with every accepted frame (the receiver's listeners). */
typedef void (*tasr_can_frame_fn)(void *ctx, int index, const tasr_can_frame_t *frame,
                                  int counter, int lost_before);

typedef struct {
    const tasr_glue_can_layout_t *layout;
    uint8_t e2e_seed; /* CRC-8 state after the data id's two bytes */
    int64_t cycle_us; /* [us] the DBC cycle time */
    int32_t has_last;
    uint8_t last_ctr;
    int64_t last_us;
    uint8_t last_data[TASR_CAN_MAX_DLC];
    uint32_t counters[TASR_CAN_N_COUNTERS];
} tasr_can_rx_id_t;

typedef struct {
    int32_t n_ids;
    tasr_can_rx_id_t ids[TASR_CAN_MAX_RX_IDS];
    uint32_t unknown_id; /* ids not in the DBC */
    uint32_t filtered;   /* DBC messages this node does not accept */
    tasr_can_drop_fn on_drop;
    tasr_can_frame_fn on_frame;
    void *ctx;
} tasr_can_rx_t;

/* One accepted frame, decoded. */
typedef struct {
    int32_t index; /* which accepted id */
    int64_t timestamp_us;
    int32_t counter;
    int32_t lost_before;
    int32_t n;
    int64_t raw[TASR_CAN_MAX_SIGNALS]; /* payload signals, DBC order */
} tasr_can_decoded_t;

/* Accept the messages with these frame ids (the acceptance list, in this order); returns
 * 0, or -1 when an id is not in the DBC or there are too many. */
int tasr_can_rx_init(tasr_can_rx_t *rx, const uint32_t *frame_ids, int n);

/* Check one received frame: 1 with *out filled when it passed (can_codec.CanReceiver.feed). */
int tasr_can_rx_feed(tasr_can_rx_t *rx, const tasr_can_frame_t *frame, tasr_can_decoded_t *out);

/* A counter summed over every accepted id (CanReceiver.totals), and the frames dropped. */
uint32_t tasr_can_rx_total(const tasr_can_rx_t *rx, tasr_can_counter_t which);
uint32_t tasr_can_rx_dropped(const tasr_can_rx_t *rx);

/* The transmitter: one rolling counter per frame id (CanTransmitter). */
typedef struct {
    uint32_t frame_id[TASR_CAN_MAX_TX_IDS];
    uint8_t counter[TASR_CAN_MAX_TX_IDS];
    int32_t n;
} tasr_can_tx_t;

void tasr_can_tx_init(tasr_can_tx_t *tx);

/* The next frame of frame_id with these payload values; returns its DLC, or -1. */
int tasr_can_tx_frame(tasr_can_tx_t *tx, uint32_t frame_id, const int64_t *raw, uint8_t *data);

/* The E2E CRC of a frame (byte 0) over the data id's CRC state and bytes 1..dlc-1. */
uint8_t tasr_e2e_crc(uint8_t seed, const uint8_t *data, int dlc);
uint8_t tasr_e2e_seed(uint16_t data_id);

/* HMAC-SHA256 over the concatenation of parts (key 32 B): the full 32-byte digest. */
void tasr_hmac_sha256(const uint8_t key[TASR_CAN_KEY_LEN], const uint8_t *const *parts,
                      const uint32_t *lens, int n_parts, uint8_t out[32]);

#endif /* TASR_CAN_LINK_H */
