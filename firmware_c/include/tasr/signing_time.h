/* Signing time of a node: real time since 2015-01-01 in 10 us units, never reused.
 *
 * The C twin of protocols/signing_time.py (SigningClock, the storage record): the node's
 * real-time clock is rtc_at_zero + t_us / 10 of the injected time t_us; at boot it runs on
 * from the stored value + 1 when the RTC is behind it; every outgoing signed frame takes
 * max(previous + 1, now); a verified newer incoming timestamp is adopted. The MAVLink
 * signatures and the PWM frames' freshness value count on it.
 */
#ifndef TASR_SIGNING_TIME_H
#define TASR_SIGNING_TIME_H

#include <stdint.h>

#define TASR_TIMESTAMP_MAX (((int64_t)1 << 48) - 1) /* [10 us] 48-bit field (until 2104) */
#define TASR_US_PER_UNIT 10                         /* [us] one signing timestamp unit */
#define TASR_STORED_LEN 8 /* [B] 48-bit timestamp (LE) + CRC-16/CCITT-FALSE of it */

typedef struct {
    int64_t anchor_us;      /* [us] the RTC reads anchor_reading then */
    int64_t anchor_reading; /* [10 us] */
    int64_t ppm;            /* [ppm] RTC rate error */
    int32_t has_stored;
    int64_t stored;   /* [10 us] the storage's timestamp at boot */
    int64_t boot_us;  /* [us] */
    int64_t boot_lead; /* [10 us] how far the clock runs ahead of the RTC since boot */
    int64_t last;      /* [10 us] the newest timestamp used or adopted */
} tasr_signing_clock_t;

void tasr_signing_clock_init(tasr_signing_clock_t *c, int64_t rtc_at_zero, const int64_t *stored,
                             int64_t boot_us);
void tasr_signing_clock_start_rtc(tasr_signing_clock_t *c, int64_t rtc_at_zero, int64_t boot_us);
int64_t tasr_signing_rtc(const tasr_signing_clock_t *c, int64_t t_us);
int64_t tasr_signing_now(const tasr_signing_clock_t *c, int64_t t_us);
int64_t tasr_signing_boot_timestamp(const tasr_signing_clock_t *c);
/* The next outgoing timestamp at t_us; capped at TASR_TIMESTAMP_MAX (48 bits). */
int64_t tasr_signing_next(tasr_signing_clock_t *c, int64_t t_us);
void tasr_signing_observe(tasr_signing_clock_t *c, int64_t stamp);
int64_t tasr_signing_stored_value(const tasr_signing_clock_t *c, int64_t t_us);

/* The storage record of a timestamp; decode returns 0 when there is none or it is
 * damaged (then *stamp is untouched). */
void tasr_signing_encode_stored(int64_t stamp, uint8_t out[TASR_STORED_LEN]);
int tasr_signing_decode_stored(const uint8_t *record, int len, int64_t *stamp);

#endif /* TASR_SIGNING_TIME_H */
