/* Signing time (signing_time.h; protocols/signing_time.py is the specification). */
#include "tasr/signing_time.h"

#define PPM 1000000 /* [ppm] parts per million in one */
#define CRC16_INIT 0xFFFFu /* CRC-16/CCITT-FALSE (binascii.crc_hqx) initial value */

/* floor(a / b) for b > 0 (Python's //) */
static int64_t floor_div(int64_t a, int64_t b)
{
    int64_t q = a / b;
    return (a % b != 0 && a < 0) ? q - 1 : q;
}

int64_t tasr_signing_rtc(const tasr_signing_clock_t *c, int64_t t_us)
{
    int64_t dt = t_us - c->anchor_us;
    int64_t r = c->anchor_reading + floor_div(dt * (PPM + c->ppm), (int64_t)TASR_US_PER_UNIT * PPM);
    return r > 0 ? r : 0;
}

int64_t tasr_signing_now(const tasr_signing_clock_t *c, int64_t t_us)
{
    return tasr_signing_rtc(c, t_us) + c->boot_lead;
}

static void boot(tasr_signing_clock_t *c, int64_t boot_us)
{
    c->boot_us = boot_us;
    int64_t floor = c->has_stored ? c->stored : -1;
    int64_t lead = floor + 1 - tasr_signing_rtc(c, boot_us);
    c->boot_lead = lead > 0 ? lead : 0;
    c->last = tasr_signing_now(c, boot_us) - 1;
}

void tasr_signing_clock_init(tasr_signing_clock_t *c, int64_t rtc_at_zero, const int64_t *stored,
                             int64_t boot_us)
{
    c->anchor_us = 0;
    c->anchor_reading = rtc_at_zero;
    c->ppm = 0;
    c->has_stored = stored != 0;
    c->stored = stored != 0 ? *stored : 0;
    boot(c, boot_us);
}

void tasr_signing_clock_start_rtc(tasr_signing_clock_t *c, int64_t rtc_at_zero, int64_t boot_us)
{
    c->anchor_us = 0;
    c->anchor_reading = rtc_at_zero;
    boot(c, boot_us);
}

int64_t tasr_signing_boot_timestamp(const tasr_signing_clock_t *c)
{
    return tasr_signing_now(c, c->boot_us);
}

int64_t tasr_signing_next(tasr_signing_clock_t *c, int64_t t_us)
{
    int64_t now = tasr_signing_now(c, t_us);
    int64_t stamp = c->last + 1 > now ? c->last + 1 : now;
    if (stamp > TASR_TIMESTAMP_MAX) {
        stamp = TASR_TIMESTAMP_MAX; /* 2104: the Python model raises here */
    }
    c->last = stamp;
    return stamp;
}

void tasr_signing_observe(tasr_signing_clock_t *c, int64_t stamp)
{
    if (stamp > c->last) {
        c->last = stamp;
    }
}

int64_t tasr_signing_stored_value(const tasr_signing_clock_t *c, int64_t t_us)
{
    int64_t now = tasr_signing_now(c, t_us);
    return c->last > now ? c->last : now;
}

/* CRC-16/CCITT-FALSE: poly 0x1021, MSB first (binascii.crc_hqx) */
static uint16_t crc16_ccitt(const uint8_t *data, int len, uint16_t crc)
{
    for (int i = 0; i < len; i++) {
        crc = (uint16_t)(crc ^ ((uint16_t)data[i] << 8));
        for (int b = 0; b < 8; b++) {
            crc = (uint16_t)((crc & 0x8000u) ? ((unsigned)crc << 1) ^ 0x1021u : (unsigned)crc << 1);
        }
    }
    return crc;
}

void tasr_signing_encode_stored(int64_t stamp, uint8_t out[TASR_STORED_LEN])
{
    for (int i = 0; i < 6; i++) {
        out[i] = (uint8_t)((uint64_t)stamp >> (8 * i));
    }
    uint16_t crc = crc16_ccitt(out, 6, CRC16_INIT);
    out[6] = (uint8_t)crc;
    out[7] = (uint8_t)(crc >> 8);
}

int tasr_signing_decode_stored(const uint8_t *record, int len, int64_t *stamp)
{
    if (record == 0 || len != TASR_STORED_LEN) {
        return 0;
    }
    uint16_t crc = crc16_ccitt(record, 6, CRC16_INIT);
    if (crc != (uint16_t)(record[6] | (record[7] << 8))) {
        return 0;
    }
    uint64_t v = 0;
    for (int i = 5; i >= 0; i--) {
        v = (v << 8) | record[i];
    }
    *stamp = (int64_t)v;
    return 1;
}
