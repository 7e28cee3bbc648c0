/* The STM32F405 app image: the whole firmware app (app.h) on a replay HAL, paced by SysTick.
 *
 * Each 50 Hz tick the HAL hands the app the time, UART bytes and CAN frames one tick of a
 * recording read at the STM32's HAL (gen/app_replay.h, from tools/gen_app_replay.py), and
 * the mailboxes' recorded answers; the app's PWM goes to the timers, as on the board. The
 * image reports over USART1
 *
 *     app_fnv  FNV-1a 32 over everything the app wrote, per tick in its order: the 18
 *              pulses pushed (uint16 LE), each CAN frame sent (id uint32 LE, DLC, payload),
 *              the UART bytes
 *     cycles   SysTick counts (168 MHz) per tick of tasr_app_tick
 *
 * and the host (tests/firmware_c/test_c_stm32.py) compares app_fnv with the recording's
 * outputs. The signing time's storage is RAM here, booted from the recording's record.
 */
#include <stdint.h>
#include <string.h>

#include "app_replay.h"
#include "board.h"
#include "tasr/app.h"

#define FNV_OFFSET 0x811C9DC5u /* FNV-1a 32 offset basis */
#define FNV_PRIME 0x01000193u

static tasr_app_t app; /* the firmware's RAM */

typedef struct {
    int started; /* the first tick has begun (the app boots at t = 0, as in the run) */
    uint32_t tick;
    uint32_t uart_pos;   /* next byte of the tick's UART input */
    uint32_t can_pos;    /* next frame of the tick's CAN input */
    uint32_t accept_pos; /* next mailbox answer of the tick */
    uint32_t fnv;
    uint16_t staged[TASR_PWM_CHANNELS];
    uint8_t nv[TASR_STORED_LEN];
    int nv_len; /* -1: nothing stored */
} replay_t;

static replay_t replay;

static void fnv_bytes(const uint8_t *p, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        replay.fnv = (replay.fnv ^ p[i]) * FNV_PRIME;
    }
}

static uint64_t hal_micros(void *ctx)
{
    (void)ctx;
    return replay.started ? (uint64_t)replay_t_us[replay.tick] : 0u;
}

static size_t hal_uart_write(void *ctx, const uint8_t *data, size_t len)
{
    (void)ctx;
    fnv_bytes(data, len);
    return len; /* the transmit buffer takes everything (acceptance is the link's) */
}

static size_t hal_uart_read(void *ctx, uint8_t *buf, size_t cap)
{
    (void)ctx;
    uint32_t end = replay_uart_at[replay.tick + 1];
    size_t n = end - replay.uart_pos;
    n = n < cap ? n : cap;
    memcpy(buf, &replay_uart[replay.uart_pos], n);
    replay.uart_pos += (uint32_t)n;
    return n;
}

static int hal_can_send(void *ctx, uint32_t id, const uint8_t *data, uint8_t dlc)
{
    (void)ctx;
    uint8_t head[5] = {(uint8_t)id, (uint8_t)(id >> 8), (uint8_t)(id >> 16), (uint8_t)(id >> 24),
                       dlc};
    fnv_bytes(head, sizeof head);
    fnv_bytes(data, dlc);
    if (replay.accept_pos < replay_accept_at[replay.tick + 1]) {
        return replay_accept[replay.accept_pos++]; /* as the recorded mailbox answered */
    }
    return 1;
}

static int hal_can_recv(void *ctx, tasr_can_frame_t *frame)
{
    (void)ctx;
    if (replay.can_pos >= replay_can_at[replay.tick + 1]) {
        return 0;
    }
    *frame = replay_can[replay.can_pos++];
    return 1;
}

static void hal_pwm_write(void *ctx, unsigned channel, uint16_t pulse_us)
{
    (void)ctx;
    replay.staged[channel] = pulse_us;
    board_pwm_write(channel, pulse_us);
}

static void hal_pwm_push(void *ctx)
{
    (void)ctx;
    board_pwm_push();
    for (unsigned ch = 0; ch < TASR_PWM_CHANNELS; ch++) {
        uint8_t le[2] = {(uint8_t)replay.staged[ch], (uint8_t)(replay.staged[ch] >> 8)};
        fnv_bytes(le, sizeof le);
    }
}

static int hal_nv_read(void *ctx, const char *key, uint8_t *buf, size_t cap)
{
    (void)ctx;
    (void)key; /* one record: the signing time */
    if (replay.nv_len < 0) {
        return -1;
    }
    size_t n = (size_t)replay.nv_len < cap ? (size_t)replay.nv_len : cap;
    memcpy(buf, replay.nv, n);
    return replay.nv_len;
}

static void hal_nv_write(void *ctx, const char *key, const uint8_t *data, size_t len)
{
    (void)ctx;
    (void)key;
    if (len <= sizeof replay.nv) {
        memcpy(replay.nv, data, len);
        replay.nv_len = (int)len;
    }
}

static const tasr_hal_t hal = {
    0, hal_micros, hal_uart_write, hal_uart_read, hal_can_send, hal_can_recv, 0,
    hal_pwm_write, hal_pwm_push, hal_nv_read, hal_nv_write,
};

int main(void)
{
    int pll = board_init();
    board_uart_write("tasr-fw stm32f405: the firmware app on ");
    board_uart_write_u32(REPLAY_N_TICKS);
    board_uart_write(" recorded ticks, " REPLAY_SCENARIO "\r\n");
    board_uart_write(pll ? "clock: PLL 168 MHz\r\n"
                         : "clock: PLL not locked (emulated board without RCC)\r\n");
    replay.fnv = FNV_OFFSET;
    replay.nv_len = -1;
    if (REPLAY_HAS_STORAGE) {
        memcpy(replay.nv, replay_storage, REPLAY_STORAGE_LEN);
        replay.nv_len = (int)REPLAY_STORAGE_LEN;
    }
    if (tasr_app_init(&app, &replay_config, &hal) != 0) {
        board_uart_write("app: configuration refused\r\n");
        board_exit(1);
    }
    uint32_t min = UINT32_MAX;
    uint32_t max = 0;
    uint64_t sum = 0;
    uint32_t last = board_wait_tick();
    for (uint32_t k = 0; k < REPLAY_N_TICKS; k++) {
        replay.started = 1;
        replay.tick = k;
        replay.uart_pos = replay_uart_at[k];
        replay.can_pos = replay_can_at[k];
        replay.accept_pos = replay_accept_at[k];
        uint32_t t0 = board_systick_value();
        tasr_app_tick(&app, &hal);
        uint32_t t1 = board_systick_value();
        uint32_t now = board_wait_tick();
        /* a tick longer than the period spans SysTick reloads: count them */
        uint32_t spans = now - last - 1u;
        uint32_t counts = spans * (BOARD_SYSTICK_RELOAD + 1u) + board_systick_elapsed(t0, t1);
        last = now;
        min = counts < min ? counts : min;
        max = counts > max ? counts : max;
        sum += counts;
    }
    board_uart_write("app_fnv=");
    board_uart_write_hex(replay.fnv);
    board_uart_write(" ticks=");
    board_uart_write_u32(REPLAY_N_TICKS);
    board_uart_write(" cycles_min=");
    board_uart_write_u32(min);
    board_uart_write(" cycles_mean=");
    board_uart_write_u32((uint32_t)(sum / REPLAY_N_TICKS));
    board_uart_write(" cycles_max=");
    board_uart_write_u32(max);
    board_uart_write(" state=");
    board_uart_write_u32((uint32_t)app.state);
    board_uart_write("\r\n");
    board_exit(0);
    return 0;
}
