/* The STM32 firmware's hardware abstraction layer: clock, UART, CAN, PWM, storage.
 *
 * The C form of firmware_py/stm32/hal.py (one small interface per boundary, in the manner
 * of ArduPilot's AP_HAL): the firmware app talks to the world only through these. A board
 * (stm32/board.c), the native build in the loop, or a test double implements them; each
 * implementation fills one tasr_hal_t. Nothing here blocks.
 */
#ifndef TASR_HAL_H
#define TASR_HAL_H

#include <stddef.h>
#include <stdint.h>

#define TASR_CAN_MAX_DLC 8

/* One classic CAN frame (11-bit identifiers on this bus). */
typedef struct {
    uint64_t timestamp_us; /* [us] receive time (0 for a frame to send) */
    uint32_t arbitration_id;
    uint8_t dlc;
    uint8_t data[TASR_CAN_MAX_DLC];
} tasr_can_frame_t;

typedef struct tasr_hal {
    void *ctx; /* the implementation's own state, passed back to every call */

    /* Monotonic time [us]. In lockstep it is the scheduler's stopped clock. */
    uint64_t (*micros)(void *ctx);

    /* Queue bytes for transmission; return how many were accepted (the rest are dropped
     * and counted by the implementation, as a DMA ring buffer would). */
    size_t (*uart_write)(void *ctx, const uint8_t *data, size_t len);

    /* Copy up to cap received bytes into buf; return how many (0 when none). */
    size_t (*uart_read)(void *ctx, uint8_t *buf, size_t cap);

    /* Queue one frame; return 0 (and count it) if the transmit mailboxes are full. */
    int (*can_send)(void *ctx, uint32_t arbitration_id, const uint8_t *data, uint8_t dlc);

    /* Pop the oldest received frame into *frame; return 0 when the FIFO is empty. */
    int (*can_recv)(void *ctx, tasr_can_frame_t *frame);

    /* Configure the acceptance filters: a frame is received when id & mask equals
     * filter_id & mask for one (filter_id, mask) pair (bxCAN's filter banks); may be NULL
     * on a port without hardware filters. */
    void (*can_set_filters)(void *ctx, const uint32_t *filter_ids, const uint32_t *masks,
                            size_t n);

    /* Stage the pulse width [us] of one channel (0-based); push commits the tick's
     * writes together (preloaded compare registers take effect at the next update). */
    void (*pwm_write)(void *ctx, unsigned channel, uint16_t pulse_us);
    void (*pwm_push)(void *ctx);

    /* Persistent storage (flash EEPROM emulation, backup SRAM): the record stored under
     * key copied into buf (at most cap bytes), its length, or -1 when there is none;
     * write replaces it. Both NULL on a board without storage. */
    int (*nv_read)(void *ctx, const char *key, uint8_t *buf, size_t cap);
    void (*nv_write)(void *ctx, const char *key, const uint8_t *data, size_t len);
} tasr_hal_t;

#endif /* TASR_HAL_H */
