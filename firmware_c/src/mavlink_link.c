/* The MAVLink 2 link of the STM32 (mavlink_link.h; protocols/mavlink_codec.py is the
 * specification, function by function: feed, _accept, _fail, _skipped, _rescan_from). */
#include "tasr/mavlink_link.h"

#include <math.h>
#include <string.h>

#define MAGIC_V2 0xFD
#define IFLAG_SIGNED 0x01

/* The message ids, CRC_EXTRA and full payload lengths of the accepted messages (mavgen). */
static const struct {
    uint32_t msgid;
    uint8_t crc_extra;
    uint8_t max_len;
} rx_specs[TASR_MAV_N_RX] = {
    {MAVLINK_MSG_ID_HEARTBEAT, MAVLINK_MSG_ID_HEARTBEAT_CRC, MAVLINK_MSG_ID_HEARTBEAT_LEN},
    {MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED_CRC,
     MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED_LEN},
    {MAVLINK_MSG_ID_VISION_POSITION_ESTIMATE, MAVLINK_MSG_ID_VISION_POSITION_ESTIMATE_CRC,
     MAVLINK_MSG_ID_VISION_POSITION_ESTIMATE_LEN},
    {MAVLINK_MSG_ID_COMMAND_LONG, MAVLINK_MSG_ID_COMMAND_LONG_CRC, MAVLINK_MSG_ID_COMMAND_LONG_LEN},
};

#define ARM_FORCE_MAGIC 21196.0        /* COMPONENT_ARM_DISARM param2 that forces it */
#define DO_SET_MODE_MAX 16777216.0     /* 2^24: custom modes exact in a float32 param */

static int spec_of(uint32_t msgid)
{
    for (int i = 0; i < TASR_MAV_N_RX; i++) {
        if (rx_specs[i].msgid == msgid) {
            return i;
        }
    }
    return -1;
}

void tasr_mav_rx_reset(tasr_mav_rx_t *rx)
{
    rx->boot = tasr_signing_boot_timestamp(rx->clock);
    rx->now = rx->boot;
    rx->has_clock_now = 0;
    rx->n_streams = 0;
    rx->n_seq = 0;
    rx->n = 0;
    rx->bad_until = 0;
    rx->inside_until = 0;
    rx->overlap_counted = 0;
    rx->verified = 0;
    memset(rx->counters, 0, sizeof rx->counters);
    rx->n_records = 0;
}

uint32_t tasr_mav_rx_dropped(const tasr_mav_rx_t *rx)
{
    const uint32_t *c = rx->counters;
    return c[TASR_MAV_CRC_ERROR] + c[TASR_MAV_UNKNOWN_ID] + c[TASR_MAV_BAD_LENGTH] +
           c[TASR_MAV_BAD_FLAGS] + c[TASR_MAV_UNSIGNED] + c[TASR_MAV_BAD_SIGNATURE] +
           c[TASR_MAV_REPLAYED] + c[TASR_MAV_FUTURE] + c[TASR_MAV_NON_FINITE] +
           c[TASR_MAV_OUT_OF_RANGE] + c[TASR_MAV_WRONG_TARGET];
}

/* _count: one drop of this kind, reported to the app as it happens */
static void count(tasr_mav_rx_t *rx, int kind, int msg)
{
    rx->counters[kind]++;
    if (rx->on_drop != 0) {
        rx->on_drop(rx->ctx, kind, msg);
    }
}

/* _fail: a failed candidate is counted once per corrupted region */
static void fail(tasr_mav_rx_t *rx, int start, int span, int kind, int msg)
{
    if (start >= rx->bad_until) {
        count(rx, kind, msg);
    }
    if (start + span > rx->bad_until) {
        rx->bad_until = start + span;
    }
}

/* _skipped: bytes [start, end) skipped, but not those of a frame accepted */
static void skipped(tasr_mav_rx_t *rx, int start, int end)
{
    int from = start > rx->inside_until ? start : rx->inside_until;
    if (end > from) {
        rx->counters[TASR_MAV_BYTES_SKIPPED] += (uint32_t)(end - from);
    }
}

static int find_magic(const uint8_t *buf, int from, int end)
{
    for (int j = from; j < end; j++) {
        if (buf[j] == MAGIC_V2) {
            return j;
        }
    }
    return -1;
}

/* _may_be_signed: whether the 0xFD at j may start a signed frame of this link */
static int may_be_signed(const uint8_t *buf, int j, int n)
{
    if (j + 2 < n && buf[j + 2] != IFLAG_SIGNED) {
        return 0;
    }
    if (j + 9 < n) {
        uint32_t msgid = buf[j + 7] | ((uint32_t)buf[j + 8] << 8) | ((uint32_t)buf[j + 9] << 16);
        int s = spec_of(msgid);
        return s >= 0 && 0 < buf[j + 1] && buf[j + 1] <= rx_specs[s].max_len;
    }
    return 1;
}

static int rescan_from(const uint8_t *buf, int start, int end, int n)
{
    int j = find_magic(buf, start, end);
    while (j >= 0) {
        if (may_be_signed(buf, j, n)) {
            return j;
        }
        j = find_magic(buf, j + 1, end);
    }
    return end;
}

static uint16_t frame_crc(const uint8_t *frame, int end_crc, uint8_t extra)
{
    uint16_t crc = crc_calculate(&frame[1], (uint16_t)(end_crc - 1));
    crc_accumulate(extra, &crc);
    return crc;
}

/* the 6-byte signature of a frame: SHA-256(key || frame[0 : end of timestamp]) */
static int signature_ok(const tasr_mav_rx_t *rx, const uint8_t *frame, int len)
{
    mavlink_sha256_ctx ctx;
    uint8_t sig[6];
    mavlink_sha256_init(&ctx);
    mavlink_sha256_update(&ctx, rx->key, TASR_MAV_KEY_LEN);
    mavlink_sha256_update(&ctx, frame, (uint32_t)(len - 6));
    mavlink_sha256_final_48(&ctx, sig);
    return memcmp(sig, &frame[len - 6], 6) == 0;
}

/* _check_float: 0 when -bound <= v <= bound, else the problem's kind */
static int check_float(double v, double bound)
{
    if (-bound <= v && v <= bound) {
        return 0;
    }
    if (!isfinite(v)) {
        return TASR_MAV_NON_FINITE;
    }
    return TASR_MAV_OUT_OF_RANGE;
}

/* MavMessage.check of each accepted message: 0, or the kind of its first problem */
static int check_record(const tasr_mav_rx_t *rx, const tasr_mav_record_t *r, uint8_t status)
{
    const tasr_mav_limits_t *l = &rx->limits;
    switch (r->msg) {
    case TASR_MAV_RX_HEARTBEAT:
        return status < MAV_STATE_ENUM_END ? 0 : TASR_MAV_OUT_OF_RANGE; /* a MAV_STATE */
    case TASR_MAV_RX_SET_POSITION_TARGET: {
        const double v[11] = {r->u.ref.x,   r->u.ref.y,   r->u.ref.z,   r->u.ref.vx,
                              r->u.ref.vy,  r->u.ref.vz,  r->u.ref.afx, r->u.ref.afy,
                              r->u.ref.afz, r->u.ref.yaw, r->u.ref.yaw_rate};
        const double b[11] = {l->position_m,   l->position_m,   l->position_m,
                              l->velocity_m_s, l->velocity_m_s, l->velocity_m_s,
                              l->accel_m_s2,   l->accel_m_s2,   l->accel_m_s2,
                              l->yaw_rad,      l->yaw_rate_rad_s};
        for (int i = 0; i < 11; i++) {
            int k = check_float(v[i], b[i]);
            if (k != 0) {
                return k;
            }
        }
        return 0; /* type_mask and coordinate_frame: checked by the caller */
    }
    case TASR_MAV_RX_VISION_POSITION: {
        const double v[3] = {r->u.fix.x, r->u.fix.y, r->u.fix.z};
        for (int i = 0; i < 3; i++) {
            int k = check_float(v[i], l->position_m);
            if (k != 0) {
                return k;
            }
        }
        return 0;
    }
    default: { /* COMMAND_LONG: only arm/disarm and mode changes are judged */
        double p1 = r->u.cmd.param1;
        double p2 = r->u.cmd.param2;
        if (r->u.cmd.command != MAV_CMD_COMPONENT_ARM_DISARM &&
            r->u.cmd.command != MAV_CMD_DO_SET_MODE) {
            return 0;
        }
        if (!isfinite(p1) || !isfinite(p2)) {
            return TASR_MAV_NON_FINITE;
        }
        if (r->u.cmd.command == MAV_CMD_COMPONENT_ARM_DISARM) {
            if (p1 != 0.0 && p1 != 1.0) {
                return TASR_MAV_OUT_OF_RANGE; /* 0 (disarm) or 1 (arm) */
            }
            return p2 != 0.0 && p2 != ARM_FORCE_MAGIC ? TASR_MAV_OUT_OF_RANGE : 0;
        }
        if (!(p1 == floor(p1) && 0.0 <= p1 && p1 <= 255.0)) {
            return TASR_MAV_OUT_OF_RANGE; /* an integral MAV_MODE */
        }
        if (!(p2 == floor(p2) && 0.0 <= p2 && p2 < DO_SET_MODE_MAX)) {
            return TASR_MAV_OUT_OF_RANGE; /* an integral custom mode */
        }
        return 0;
    }
    }
}

static int64_t *stream_of(tasr_mav_rx_t *rx, uint8_t link_id, uint8_t sysid, uint8_t compid)
{
    for (int i = 0; i < rx->n_streams; i++) {
        if (rx->streams[i].link_id == link_id && rx->streams[i].sysid == sysid &&
            rx->streams[i].compid == compid) {
            return &rx->streams[i].stamp;
        }
    }
    return 0;
}

static void stream_set(tasr_mav_rx_t *rx, uint8_t link_id, uint8_t sysid, uint8_t compid,
                       int64_t stamp)
{
    int64_t *last = stream_of(rx, link_id, sysid, compid);
    if (last != 0) {
        *last = stamp;
        return;
    }
    int i = rx->n_streams;
    if (i == TASR_MAV_STREAMS) { /* full: the stream heard longest ago makes room */
        memmove(&rx->streams[0], &rx->streams[1], sizeof rx->streams[0] * (TASR_MAV_STREAMS - 1));
        i = TASR_MAV_STREAMS - 1;
    } else {
        rx->n_streams++;
    }
    rx->streams[i].link_id = link_id;
    rx->streams[i].sysid = sysid;
    rx->streams[i].compid = compid;
    rx->streams[i].stamp = stamp;
}

static void follow_seq(tasr_mav_rx_t *rx, uint8_t sysid, uint8_t compid, uint8_t seq)
{
    for (int i = 0; i < rx->n_seq; i++) {
        if (rx->seqs[i].sysid == sysid && rx->seqs[i].compid == compid) {
            rx->counters[TASR_MAV_SEQ_LOST] += (uint8_t)(seq - rx->seqs[i].seq - 1);
            rx->seqs[i].seq = seq;
            return;
        }
    }
    int i = rx->n_seq;
    if (i == TASR_MAV_SEQ_SOURCES) {
        memmove(&rx->seqs[0], &rx->seqs[1], sizeof rx->seqs[0] * (TASR_MAV_SEQ_SOURCES - 1));
        i = TASR_MAV_SEQ_SOURCES - 1;
    } else {
        rx->n_seq++;
    }
    rx->seqs[i].sysid = sysid;
    rx->seqs[i].compid = compid;
    rx->seqs[i].seq = seq;
}

static uint64_t le(const uint8_t *p, int n)
{
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; i--) {
        v = (v << 8) | p[i];
    }
    return v;
}

/* _accept: the checks after the CRC (signing, sequence, decoding, values, targets);
 * 1 with *rec filled when the frame passed */
static int accept(tasr_mav_rx_t *rx, const uint8_t *frame, int total, int s, int is_signed,
                  tasr_mav_record_t *rec)
{
    uint8_t sysid = frame[5];
    uint8_t compid = frame[6];
    uint8_t seq = frame[4];
    rx->verified = 0;
    if (is_signed && rx->has_key) {
        uint8_t link_id = frame[total - 13];
        int64_t stamp = (int64_t)le(&frame[total - 12], 6);
        if (!signature_ok(rx, frame, total)) { /* first: a forgery touches nothing */
            count(rx, TASR_MAV_BAD_SIGNATURE, s);
            return 0;
        }
        rx->verified = 1;
        if (stamp < rx->boot) {
            count(rx, TASR_MAV_REPLAYED, s); /* signed before this boot */
            return 0;
        }
        if (rx->has_clock_now && rx->has_future_window &&
            stamp > rx->clock_now + rx->future_window) {
            count(rx, TASR_MAV_FUTURE, s);
            return 0;
        }
        const int64_t *last = stream_of(rx, link_id, sysid, compid);
        int64_t current = rx->now;
        if (rx->has_clock_now && rx->clock_now > current) {
            current = rx->clock_now;
        }
        if ((last != 0 && stamp <= *last) ||
            (last == 0 && stamp + TASR_MAV_NEW_STREAM_WINDOW < current)) {
            count(rx, TASR_MAV_REPLAYED, s); /* not newer */
            return 0;
        }
        stream_set(rx, link_id, sysid, compid, stamp);
        if (stamp > rx->now) {
            rx->now = stamp;
        }
        tasr_signing_observe(rx->clock, stamp);
    } else if (!is_signed && (rx->require_signed & (1u << s))) {
        count(rx, TASR_MAV_UNSIGNED, s);
        return 0;
    }
    follow_seq(rx, sysid, compid, seq); /* authentic: its sequence number counts */
    mavlink_message_t msg;
    memset(&msg, 0, sizeof msg);
    msg.len = frame[1];
    memcpy(_MAV_PAYLOAD_NON_CONST(&msg), &frame[TASR_MAV_HEADER_LEN], frame[1]);
    rec->msg = s;
    rec->sysid = sysid;
    rec->compid = compid;
    int kind = 0;
    int target_sys = -1;
    int target_comp = -1;
    switch (s) {
    case TASR_MAV_RX_HEARTBEAT: {
        mavlink_heartbeat_t m;
        mavlink_msg_heartbeat_decode(&msg, &m);
        kind = check_record(rx, rec, m.system_status);
        break;
    }
    case TASR_MAV_RX_SET_POSITION_TARGET: {
        mavlink_set_position_target_local_ned_t m;
        mavlink_msg_set_position_target_local_ned_decode(&msg, &m);
        rec->u.ref.time_boot_ms = m.time_boot_ms;
        rec->u.ref.x = m.x;
        rec->u.ref.y = m.y;
        rec->u.ref.z = m.z;
        rec->u.ref.vx = m.vx;
        rec->u.ref.vy = m.vy;
        rec->u.ref.vz = m.vz;
        rec->u.ref.afx = m.afx;
        rec->u.ref.afy = m.afy;
        rec->u.ref.afz = m.afz;
        rec->u.ref.yaw = m.yaw;
        rec->u.ref.yaw_rate = m.yaw_rate;
        kind = check_record(rx, rec, 0);
        if (kind == 0 && (m.type_mask != 0 || m.coordinate_frame != MAV_FRAME_LOCAL_NED)) {
            kind = TASR_MAV_OUT_OF_RANGE; /* the firmware uses every field, in LOCAL_NED */
        }
        target_sys = m.target_system;
        target_comp = m.target_component;
        break;
    }
    case TASR_MAV_RX_VISION_POSITION: {
        mavlink_vision_position_estimate_t m;
        mavlink_msg_vision_position_estimate_decode(&msg, &m);
        rec->u.fix.usec = m.usec;
        rec->u.fix.x = m.x;
        rec->u.fix.y = m.y;
        rec->u.fix.z = m.z;
        kind = check_record(rx, rec, 0);
        break;
    }
    default: {
        mavlink_command_long_t m;
        mavlink_msg_command_long_decode(&msg, &m);
        rec->u.cmd.command = m.command;
        rec->u.cmd.param1 = m.param1;
        rec->u.cmd.param2 = m.param2;
        kind = check_record(rx, rec, 0);
        target_sys = m.target_system;
        target_comp = m.target_component;
        break;
    }
    }
    if (kind != 0) {
        count(rx, kind, s);
        return 0;
    }
    if (target_sys >= 0 &&
        (target_sys != rx->system_id || (target_comp != rx->component_id && target_comp != 0))) {
        count(rx, TASR_MAV_WRONG_TARGET, s);
        return 0;
    }
    rx->counters[TASR_MAV_FRAMES_OK]++;
    return 1;
}

void tasr_mav_rx_feed(tasr_mav_rx_t *rx, const uint8_t *data, int len, int64_t t_us)
{
    rx->has_clock_now = 1;
    rx->clock_now = tasr_signing_now(rx->clock, t_us);
    if (len > TASR_MAV_RX_BUF - rx->n) {
        len = TASR_MAV_RX_BUF - rx->n; /* cannot happen: a read is at most TASR_MAV_READ_MAX */
    }
    memcpy(&rx->buf[rx->n], data, (size_t)len);
    rx->n += len;
    uint8_t *buf = rx->buf;
    int n = rx->n;
    int pos = 0;
    rx->n_records = 0;
    for (;;) {
        int i = find_magic(buf, pos, n);
        if (i < 0) {
            skipped(rx, pos, n);
            pos = n;
            break;
        }
        skipped(rx, pos, i);
        pos = i;
        if (n - pos < TASR_MAV_HEADER_LEN) {
            break;
        }
        int mlen = buf[pos + 1];
        int iflags = buf[pos + 2];
        int is_signed = (iflags & IFLAG_SIGNED) != 0;
        int total = TASR_MAV_HEADER_LEN + mlen + TASR_MAV_CRC_LEN +
                    (is_signed ? TASR_MAV_SIGNATURE_LEN : 0);
        if (iflags & ~IFLAG_SIGNED) {
            fail(rx, pos, total, TASR_MAV_BAD_FLAGS, -1);
            skipped(rx, pos, pos + 1);
            pos += 1;
            continue;
        }
        uint32_t msgid =
            buf[pos + 7] | ((uint32_t)buf[pos + 8] << 8) | ((uint32_t)buf[pos + 9] << 16);
        int s = spec_of(msgid);
        if (s < 0) {
            fail(rx, pos, total, TASR_MAV_UNKNOWN_ID, -1);
            skipped(rx, pos, pos + 1);
            pos += 1;
            continue;
        }
        if (mlen == 0 || mlen > rx_specs[s].max_len) {
            fail(rx, pos, total, TASR_MAV_BAD_LENGTH, s);
            skipped(rx, pos, pos + 1);
            pos += 1;
            continue;
        }
        int inside = pos < rx->inside_until; /* starts inside a frame already accepted */
        if (inside && !(is_signed && rx->has_key)) {
            skipped(rx, pos, pos + 1); /* only a signed frame may overlap an accepted one */
            pos += 1;
            continue;
        }
        if (n - pos < total) {
            break; /* wait for the rest */
        }
        int end_crc = pos + TASR_MAV_HEADER_LEN + mlen;
        uint16_t crc = frame_crc(&buf[pos], end_crc - pos, rx_specs[s].crc_extra);
        if (crc != (uint16_t)(buf[end_crc] | (buf[end_crc + 1] << 8))) {
            fail(rx, pos, total, TASR_MAV_CRC_ERROR, s);
            skipped(rx, pos, pos + 1);
            pos += 1;
            continue;
        }
        tasr_mav_record_t *rec = &rx->records[rx->n_records];
        int got = accept(rx, &buf[pos], total, s, is_signed, rec);
        int sig_start = end_crc + TASR_MAV_CRC_LEN;
        if (!got) {
            /* a dropped frame hides nothing: resync one byte on (a verified frame's bytes up
             * to its signature are its own); failed candidates inside are not recounted */
            if (pos + total > rx->bad_until) {
                rx->bad_until = pos + total;
            }
            int skip = rx->verified ? sig_start - pos : 1;
            skipped(rx, pos, pos + skip);
            pos += skip;
            continue;
        }
        if (inside && !rx->overlap_counted) {
            /* an authentic frame started inside the one accepted before it */
            rx->overlap_counted = 1;
            count(rx, TASR_MAV_OVERLAP, s);
        }
        int end = pos + total;
        int start = rx->verified ? sig_start : pos + 1;
        int nxt = rx->has_key ? rescan_from(buf, start, end, n) : end;
        if (nxt < end) {
            rx->inside_until = end;
            rx->overlap_counted = 0;
        }
        rx->bad_until = end; /* a valid frame ends any corrupted region */
        rec->frame_at = (int16_t)pos; /* < TASR_MAV_RX_BUF */
        rec->frame_len = (int16_t)total;
        rx->n_records++;
        pos = nxt;
    }
    if (rx->on_frame != 0) { /* the listeners, once the chunk is consumed, in order */
        for (int k = 0; k < rx->n_records; k++) {
            rx->on_frame(rx->ctx, &buf[rx->records[k].frame_at], rx->records[k].frame_len);
        }
    }
    memmove(buf, &buf[pos], (size_t)(n - pos));
    rx->n = n - pos;
    rx->bad_until = rx->bad_until - pos > 0 ? rx->bad_until - pos : 0;
    rx->inside_until = rx->inside_until - pos > 0 ? rx->inside_until - pos : 0;
}

/* --- the encoder -------------------------------------------------------------------------- */

void tasr_mav_tx_reset(tasr_mav_tx_t *tx, const uint8_t key[TASR_MAV_KEY_LEN], uint8_t link_id)
{
    memset(&tx->status, 0, sizeof tx->status);
    memset(&tx->signing, 0, sizeof tx->signing);
    if (key != 0) {
        memcpy(tx->signing.secret_key, key, TASR_MAV_KEY_LEN);
    }
    tx->signing.link_id = link_id;
    memset(tx->saturated, 0, sizeof tx->saturated);
    tx->n_saturated_kinds = 0;
}

void tasr_mav_tx_count_saturated(tasr_mav_tx_t *tx, tasr_mav_tx_msg_t msg)
{
    if (tx->saturated[msg] == 0) {
        tx->saturated_order[tx->n_saturated_kinds++] = (int32_t)msg;
    }
    tx->saturated[msg]++;
}

int tasr_mav_tx_encode(tasr_mav_tx_t *tx, tasr_mav_tx_msg_t msg, const void *payload,
                       int64_t t_us, uint8_t *out)
{
    int sign = tx->has_signing && (tx->signed_messages & (1u << msg));
    if (sign) {
        tx->signing.timestamp = (uint64_t)tasr_signing_next(tx->clock, t_us);
        tx->signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
        tx->status.signing = &tx->signing;
    } else {
        tx->status.signing = 0;
    }
    mavlink_message_t m;
    uint8_t sys = tx->system_id;
    uint8_t comp = tx->component_id;
    mavlink_status_t *st = &tx->status;
    switch (msg) {
    case TASR_MAV_TX_HEARTBEAT:
        mavlink_msg_heartbeat_encode_status(sys, comp, st, &m, payload);
        break;
    case TASR_MAV_TX_ATTITUDE:
        mavlink_msg_attitude_encode_status(sys, comp, st, &m, payload);
        break;
    case TASR_MAV_TX_LOCAL_POSITION:
        mavlink_msg_local_position_ned_encode_status(sys, comp, st, &m, payload);
        break;
    case TASR_MAV_TX_SERVO_OUTPUT_RAW:
        mavlink_msg_servo_output_raw_encode_status(sys, comp, st, &m, payload);
        break;
    case TASR_MAV_TX_SYS_STATUS:
        mavlink_msg_sys_status_encode_status(sys, comp, st, &m, payload);
        break;
    case TASR_MAV_TX_DEBUG_VECT:
        mavlink_msg_debug_vect_encode_status(sys, comp, st, &m, payload);
        break;
    default:
        mavlink_msg_command_ack_encode_status(sys, comp, st, &m, payload);
        break;
    }
    tx->status.signing = 0;
    return (int)mavlink_msg_to_send_buffer(out, &m);
}
