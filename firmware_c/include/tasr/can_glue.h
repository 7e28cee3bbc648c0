/* The generated CAN codec as the firmware app sees it (tools/gen_codec_glue.py writes the
 * definitions into the build directory from protocols/tasr.dbc; the pack, unpack and range
 * checks are cantools' generated code, nothing of them written by hand).
 */
#ifndef TASR_CAN_GLUE_H
#define TASR_CAN_GLUE_H

#include <stddef.h>
#include <stdint.h>

#define TASR_CAN_MAX_SIGNALS 8 /* payload signals of one frame (classic CAN: 8 bytes) */

/* What the DBC says of one message beyond its signals (can_codec.MessageLayout). */
typedef struct {
    uint32_t frame_id;
    uint8_t dlc;            /* [B] */
    uint16_t data_id;       /* E2EDataID */
    uint16_t cycle_time_ms; /* GenMsgCycleTime [ms] */
    int32_t n_payload;      /* payload signals (E2E CRC and counter apart) */
    uint32_t authenticator; /* SecOCAuthenticator: the frame carrying this one's MAC (0: none) */
    uint16_t secoc_data_id; /* SecOCDataID of an authenticator frame */
    uint8_t secoc_key_id;   /* SecOCKeyId of an authenticator frame */
} tasr_glue_can_layout_t;

extern const tasr_glue_can_layout_t tasr_glue_can_layouts[];
extern const int tasr_glue_can_n_layouts;

/* The payload signals raw[] (DBC order) and the counter -> the frame, CRC byte 0 left 0;
 * returns the DLC, or -1 for an id not in the DBC. */
int tasr_glue_can_pack_payload(uint32_t frame_id, uint8_t counter, const int64_t *raw,
                               uint8_t *dst, size_t size);

/* A frame -> its payload signals (sign-extended); returns their count, or -1. */
int tasr_glue_can_unpack_payload(uint32_t frame_id, const uint8_t *src, size_t size,
                                 int64_t *raw);

/* The first payload signal outside its DBC [min, max], or -1 when every one is inside. */
int tasr_glue_can_first_out_of_range(uint32_t frame_id, const int64_t *raw);

#endif /* TASR_CAN_GLUE_H */
