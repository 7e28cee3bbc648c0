/* The CAN link of the STM32 (can_link.h; protocols/can_codec.py and protocols/secoc.py
 * are the specification). */
#include "tasr/can_link.h"

#include <string.h>

#include "mavlink_sha256.h"

#define CRC8_POLY 0x1D /* SAE J1850 */
#define CRC8_INIT 0xFF
#define CRC8_XOR_OUT 0xFF
#define US_PER_MS 1000

static uint8_t crc8_step(uint8_t crc, uint8_t byte)
{
    crc ^= byte;
    for (int b = 0; b < 8; b++) {
        crc = (uint8_t)((crc & 0x80) ? (crc << 1) ^ CRC8_POLY : crc << 1);
    }
    return crc;
}

uint8_t tasr_e2e_seed(uint16_t data_id)
{
    uint8_t crc = crc8_step(CRC8_INIT, (uint8_t)(data_id & 0xFF));
    return crc8_step(crc, (uint8_t)(data_id >> 8));
}

uint8_t tasr_e2e_crc(uint8_t seed, const uint8_t *data, int dlc)
{
    uint8_t crc = seed;
    for (int i = 1; i < dlc; i++) {
        crc = crc8_step(crc, data[i]);
    }
    return (uint8_t)(crc ^ CRC8_XOR_OUT);
}

static const tasr_glue_can_layout_t *layout_of(uint32_t frame_id)
{
    for (int i = 0; i < tasr_glue_can_n_layouts; i++) {
        if (tasr_glue_can_layouts[i].frame_id == frame_id) {
            return &tasr_glue_can_layouts[i];
        }
    }
    return 0;
}

int tasr_can_rx_init(tasr_can_rx_t *rx, const uint32_t *frame_ids, int n)
{
    memset(rx, 0, sizeof *rx);
    if (n > TASR_CAN_MAX_RX_IDS) {
        return -1;
    }
    for (int i = 0; i < n; i++) {
        const tasr_glue_can_layout_t *lay = layout_of(frame_ids[i]);
        if (lay == 0) {
            return -1;
        }
        rx->ids[i].layout = lay;
        rx->ids[i].e2e_seed = tasr_e2e_seed(lay->data_id);
        rx->ids[i].cycle_us = (int64_t)lay->cycle_time_ms * US_PER_MS;
    }
    rx->n_ids = n;
    return 0;
}

static void refuse(tasr_can_rx_t *rx, int kind, int index, int64_t t_us)
{
    if (rx->on_drop != 0) {
        rx->on_drop(rx->ctx, kind, index, t_us);
    }
}

int tasr_can_rx_feed(tasr_can_rx_t *rx, const tasr_can_frame_t *frame, tasr_can_decoded_t *out)
{
    int64_t t = (int64_t)frame->timestamp_us;
    int index = -1;
    for (int i = 0; i < rx->n_ids; i++) {
        if (rx->ids[i].layout->frame_id == frame->arbitration_id) {
            index = i;
            break;
        }
    }
    if (index < 0) {
        if (layout_of(frame->arbitration_id) != 0) {
            rx->filtered++;
            refuse(rx, TASR_CAN_FILTERED, -1, t);
        } else {
            rx->unknown_id++;
            refuse(rx, TASR_CAN_UNKNOWN_ID, -1, t);
        }
        return 0;
    }
    tasr_can_rx_id_t *id = &rx->ids[index];
    const tasr_glue_can_layout_t *lay = id->layout;
    if (frame->dlc != lay->dlc) {
        id->counters[TASR_CAN_WRONG_DLC]++;
        refuse(rx, TASR_CAN_WRONG_DLC, index, t);
        return 0;
    }
    if (tasr_e2e_crc(id->e2e_seed, frame->data, frame->dlc) != frame->data[0]) {
        id->counters[TASR_CAN_CRC_ERROR]++;
        refuse(rx, TASR_CAN_CRC_ERROR, index, t);
        return 0;
    }
    out->n = tasr_glue_can_unpack_payload(lay->frame_id, frame->data, frame->dlc, out->raw);
    if (tasr_glue_can_first_out_of_range(lay->frame_id, out->raw) >= 0) {
        id->counters[TASR_CAN_OUT_OF_RANGE]++; /* cantools never checks ranges on decode */
        refuse(rx, TASR_CAN_OUT_OF_RANGE, index, t);
        return 0;
    }
    int ctr = frame->data[1] & 0x0F;
    int lost = 0;
    if (id->has_last) {
        int delta = (ctr - id->last_ctr + TASR_CAN_COUNTER_MOD) % TASR_CAN_COUNTER_MOD;
        if (delta == 0) {
            if (memcmp(frame->data, id->last_data, frame->dlc) == 0) {
                id->counters[TASR_CAN_STALE_COUNTER]++; /* a repeat */
                refuse(rx, TASR_CAN_STALE_COUNTER, index, t);
            } else {
                id->counters[TASR_CAN_COUNTER_CONFLICT]++; /* a second sender */
                refuse(rx, TASR_CAN_COUNTER_CONFLICT, index, t);
            }
            return 0;
        }
        /* frames the sender can have sent since the last one: half a cycle of jitter, one
         * of slack (a late last frame); Python's // floors */
        int64_t num = t - id->last_us + id->cycle_us / 2;
        int64_t q = num / id->cycle_us;
        if (num % id->cycle_us != 0 && num < 0) {
            q -= 1;
        }
        if (delta > q + 1) {
            id->counters[TASR_CAN_REPLAYED]++; /* an old frame */
            refuse(rx, TASR_CAN_REPLAYED, index, t);
            return 0;
        }
        if (delta > 1) {
            lost = delta - 1;
            id->counters[TASR_CAN_COUNTER_JUMPS]++;
            id->counters[TASR_CAN_LOST_FRAMES] += (uint32_t)lost;
        }
    }
    id->has_last = 1;
    id->last_ctr = (uint8_t)ctr;
    id->last_us = t;
    memcpy(id->last_data, frame->data, frame->dlc);
    id->counters[TASR_CAN_FRAMES_OK]++;
    out->index = index;
    out->timestamp_us = t;
    out->counter = ctr;
    out->lost_before = lost;
    if (rx->on_frame != 0) {
        rx->on_frame(rx->ctx, index, frame, ctr, lost);
    }
    return 1;
}

uint32_t tasr_can_rx_total(const tasr_can_rx_t *rx, tasr_can_counter_t which)
{
    uint32_t total = 0;
    for (int i = 0; i < rx->n_ids; i++) {
        total += rx->ids[i].counters[which];
    }
    return total;
}

uint32_t tasr_can_rx_dropped(const tasr_can_rx_t *rx)
{
    return tasr_can_rx_total(rx, TASR_CAN_WRONG_DLC) + tasr_can_rx_total(rx, TASR_CAN_CRC_ERROR) +
           tasr_can_rx_total(rx, TASR_CAN_STALE_COUNTER) +
           tasr_can_rx_total(rx, TASR_CAN_COUNTER_CONFLICT) +
           tasr_can_rx_total(rx, TASR_CAN_REPLAYED) + tasr_can_rx_total(rx, TASR_CAN_OUT_OF_RANGE);
}

void tasr_can_tx_init(tasr_can_tx_t *tx)
{
    tx->n = 0;
}

int tasr_can_tx_frame(tasr_can_tx_t *tx, uint32_t frame_id, const int64_t *raw, uint8_t *data)
{
    const tasr_glue_can_layout_t *lay = layout_of(frame_id);
    if (lay == 0) {
        return -1;
    }
    int k = 0;
    while (k < tx->n && tx->frame_id[k] != frame_id) {
        k++;
    }
    if (k == tx->n) {
        if (tx->n == TASR_CAN_MAX_TX_IDS) {
            return -1;
        }
        tx->frame_id[k] = frame_id;
        tx->counter[k] = 0;
        tx->n++;
    }
    int dlc = tasr_glue_can_pack_payload(frame_id, tx->counter[k], raw, data, TASR_CAN_MAX_DLC);
    if (dlc < 0) {
        return -1;
    }
    data[0] = tasr_e2e_crc(tasr_e2e_seed(lay->data_id), data, dlc);
    tx->counter[k] = (uint8_t)((tx->counter[k] + 1) % TASR_CAN_COUNTER_MOD);
    return dlc;
}

/* SHA-256 of the parts (mavgen's implementation; its final_48 leaves the whole state) */
static void sha256(const uint8_t *const *parts, const uint32_t *lens, int n, const uint8_t *pad,
                   uint8_t out[32])
{
    mavlink_sha256_ctx ctx;
    uint8_t first6[6];
    mavlink_sha256_init(&ctx);
    mavlink_sha256_update(&ctx, pad, 64);
    for (int i = 0; i < n; i++) {
        mavlink_sha256_update(&ctx, parts[i], lens[i]);
    }
    mavlink_sha256_final_48(&ctx, first6);
    for (int w = 0; w < 8; w++) {
        uint32_t c = ctx.counter[w];
        out[4 * w] = (uint8_t)(c >> 24);
        out[4 * w + 1] = (uint8_t)(c >> 16);
        out[4 * w + 2] = (uint8_t)(c >> 8);
        out[4 * w + 3] = (uint8_t)c;
    }
}

void tasr_hmac_sha256(const uint8_t key[TASR_CAN_KEY_LEN], const uint8_t *const *parts,
                      const uint32_t *lens, int n_parts, uint8_t out[32])
{
    uint8_t ipad[64];
    uint8_t opad[64];
    uint8_t inner[32];
    for (int i = 0; i < 64; i++) { /* RFC 2104: a 32-byte key padded with zeros to the block */
        uint8_t k = i < TASR_CAN_KEY_LEN ? key[i] : 0;
        ipad[i] = (uint8_t)(k ^ 0x36);
        opad[i] = (uint8_t)(k ^ 0x5C);
    }
    sha256(parts, lens, n_parts, ipad, inner);
    const uint8_t *outer_parts[1] = {inner};
    const uint32_t outer_lens[1] = {32};
    sha256(outer_parts, outer_lens, 1, opad, out);
}
