/* The STM32F405 real-time image: the whole firmware app (app.h) on the board's peripherals,
 * ticked by SysTick at 50 Hz on real time (firmware = "qemu" in the real-time mode).
 *
 *   USART1 (PA9/PA10)   the Jetson's MAVLink: an interrupt-driven receive ring, polled
 *                       transmit (TXE)
 *   USART2 (PA2/PA3)    the CAN port as SLCAN (Lawicel ASCII, `t<id3><dlc><data>\r`, the
 *                       open, close and bit-rate commands): QEMU's netduinoplus2 models no
 *                       bxCAN, so in emulation the frames cross a second USART. The
 *                       acceptance filters are applied in software, as bxCAN's banks would.
 *   USART3 (PB10/PB11)  the bench line (below), host to image: the start, phase changes,
 *                       the end
 *   semihosting         the bench records, image to host: one SYS_WRITE0 trap a record,
 *                       where a USART costs the emulation a device access and a write per
 *                       byte (the tick's ~130 B of records took ~2 ms of it); a harness
 *                       channel only, the board's peripherals carry none of it
 *   SysTick, 50 Hz      the tick; with its current value the clock, read in us
 *   TIM1/8/3/4/12       the 18 PWM compare registers (board.c); the pulses also leave as the
 *                       app's PWM CAN frames
 *
 * Bench line, host to image (one command a line, '\r' ends it):
 *
 *   G<phase_us>,<rtc hex>  start: SysTick restarts, its first wrap is tick 0 at
 *                          t = phase_us; the RTC read <rtc> at t = 0 (SigningClock.start_rtc)
 *   P<phase_us>            a later tick offset: the next period is stretched by the difference
 *                          (acknowledged by a `P <phase_us>` record once applied)
 *   E                      end: store the signing time, report the counters, exit
 *   ?                      the boot line again (QEMU reads a pty only once a peer opened it)
 *
 * image to host, over semihosting ('\n' ends a line): `B <SLCAN channel open> <scenario>` booted; per tick `K <period> <state>
 * <late_us> <counts> <age x4, -1 none> <uart_tx_bytes> <missed>`, and with a control
 * result `O <period> <tau_u> <tau_w> <tau_r> <tau_u_cmd> <tau_w_cmd> <tau_r_cmd>` (Q8.23,
 * Q8.23, Q3.28: every byte written costs the emulation, so not the law's internals); per
 * detection `D <t_us>
 * <check> <subject> <state>`; `P <phase_us>` when a phase change is applied; at the end `E` and tasr_app_counters_t's fields in order,
 * the final state, `M` and the 15 MAVLink receiver counters, `C` and the CAN receiver's.
 * The app's HAL clock is read once per tick (its start), as in the firmware process.
 */
#include <stdint.h>
#include <string.h>

#include "board.h"
#include "regs.h"
#include "rt_config.h"
#include "tasr/app.h"

#define PERIOD_US 20000u                                /* [us] the control tick */
#define COUNTS_PER_US (BOARD_SYSCLK_HZ / 1000000u)      /* [1/us] SysTick counts */
#define APB1_HZ 42000000u                               /* [Hz] USART2, USART3 kernel clock */
#define UART_RX_RING 4096u                              /* [B] a power of two */
#define CAN_RX_FIFO 64u                                 /* [frames] a power of two */
#define CAN_MAX_FILTERS 28u                             /* bxCAN's filter banks */
#define LINE_MAX 40u                                    /* [B] longest SLCAN/bench line */

static tasr_app_t app; /* the firmware's RAM */

/* --- the clock: SysTick wraps at the tick instants, its count between them ------------- */

static volatile int64_t wrap_us;                   /* [us] time of the last wrap */
static volatile uint32_t cur_period_us = PERIOD_US;  /* [us] the period since then */
static volatile uint32_t next_period_us = PERIOD_US; /* [us] the one loaded at the next wrap */

void board_on_systick(void);
void board_on_systick(void)
{
    wrap_us += cur_period_us;
    cur_period_us = next_period_us;
    if (next_period_us != PERIOD_US) { /* a stretched period is loaded: the next is normal */
        SYST_RVR = BOARD_SYSTICK_RELOAD;
        next_period_us = PERIOD_US;
    }
}

static uint32_t irq_save(void)
{
    uint32_t pm;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(pm) : : "memory");
    return pm;
}

static void irq_restore(uint32_t pm)
{
    __asm__ volatile("msr primask, %0" : : "r"(pm) : "memory");
}

/* [us] since the run's common start (negative before tick 0's period began). */
static int64_t now_us(void)
{
    uint32_t pm = irq_save();
    uint32_t pend1 = SCB_ICSR & SCB_ICSR_PENDSTSET;
    uint32_t cvr = SYST_CVR;
    uint32_t pend2 = SCB_ICSR & SCB_ICSR_PENDSTSET;
    if (pend1 != pend2) {
        cvr = SYST_CVR; /* it wrapped between: read the count after the wrap */
    }
    int64_t base = wrap_us;
    uint32_t period = cur_period_us;
    if (pend2) { /* wrapped, its interrupt not taken yet */
        base += period;
        period = next_period_us;
    }
    irq_restore(pm);
    uint32_t elapsed = period * COUNTS_PER_US - 1u - cvr;
    return base + (int64_t)(elapsed / COUNTS_PER_US);
}

/* --- USARTs ------------------------------------------------------------------------------ */

static void usart_init(uint32_t base, uint32_t kernel_hz, unsigned irq)
{
    /* USARTDIV = f / (16 baud), in 1/16: the line rate is nominal under QEMU */
    USART_BRR(base) = (kernel_hz + BOARD_UART_BAUD / 2u) / BOARD_UART_BAUD;
    USART_CR1(base) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_ISER(irq / 32u) = 1u << (irq % 32u);
}

static void put_byte(uint32_t base, uint8_t b)
{
    while (!(USART_SR(base) & USART_SR_TXE)) {
    }
    USART_DR(base) = b;
}

static void put_str(uint32_t base, const char *s)
{
    for (; *s != '\0'; s++) {
        put_byte(base, (uint8_t)*s);
    }
}

/* --- bench records: semihosting ------------------------------------------------------------ */

#define SYS_WRITE0 0x04u /* semihosting: write a NUL-terminated string to the debug console */
#define BENCH_OUT 480u   /* [B] a record's buffer (the end record's ~300 B fit) */

static char bench_out[BENCH_OUT + 1u];
static uint32_t bench_out_len;

static void semihost_write0(const char *s)
{
    register uint32_t r0 __asm__("r0") = SYS_WRITE0;
    register const char *r1 __asm__("r1") = s;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
}

/* One record to the host in one trap ("\n" ends it); main-loop context only (the ISR's
 * boot-line answer traps its own constant string). */
static void bench_flush(void)
{
    bench_out[bench_out_len] = '\0';
    semihost_write0(bench_out);
    bench_out_len = 0u;
}

static void bench_str(const char *s)
{
    for (; *s != '\0'; s++) {
        if (bench_out_len == BENCH_OUT) {
            bench_flush(); /* a longer record crosses in two traps: the host joins lines */
        }
        bench_out[bench_out_len++] = *s;
    }
}

static void bench_i64(int64_t v)
{
    char buf[22];
    int i = 21;
    uint64_t u = v < 0 ? 0u - (uint64_t)v : (uint64_t)v;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + u % 10u);
        u /= 10u;
    } while (u != 0u);
    if (v < 0) {
        buf[--i] = '-';
    }
    buf[--i] = ' ';
    bench_str(&buf[i]);
}

static void bench_end(void)
{
    bench_str("\n");
    bench_flush();
}

static int hex_digit(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    return -1;
}

/* the value of n hex digits at s, or -1 */
static int64_t hex_field(const char *s, unsigned n)
{
    int64_t v = 0;
    for (unsigned i = 0; i < n; i++) {
        int d = hex_digit(s[i]);
        if (d < 0) {
            return -1;
        }
        v = v * 16 + d;
    }
    return v;
}

/* --- USART1: the Jetson's link ------------------------------------------------------------ */

static uint8_t uart_ring[UART_RX_RING];
static volatile uint32_t uart_head; /* written by the interrupt */
static uint32_t uart_tail;
static volatile uint32_t uart_overrun; /* [B] lost to a full ring */
static uint32_t uart_tx_tick;          /* [B] written this tick */

void USART1_IRQHandler(void);
void USART1_IRQHandler(void)
{
    while (USART1_SR & USART_SR_RXNE) {
        uint8_t b = (uint8_t)USART1_DR;
        if (uart_head - uart_tail < UART_RX_RING) {
            uart_ring[uart_head % UART_RX_RING] = b;
            uart_head++;
        } else {
            uart_overrun++;
        }
    }
}

/* --- USART2: the CAN port as SLCAN ----------------------------------------------------------- */

static tasr_can_frame_t can_fifo[CAN_RX_FIFO];
static volatile uint32_t can_head;
static uint32_t can_tail;
static volatile int can_open; /* the channel is open ('O'/'L') */
static volatile int can_listen_only;
static uint32_t filter_ids[CAN_MAX_FILTERS];
static uint32_t filter_masks[CAN_MAX_FILTERS];
static volatile uint32_t n_filters; /* 0: every frame (no bank configured yet) */
static char can_line[LINE_MAX];
static uint32_t can_len;

static int accepted(uint32_t id)
{
    if (n_filters == 0u) {
        return 1;
    }
    for (uint32_t i = 0; i < n_filters; i++) {
        if ((id & filter_masks[i]) == (filter_ids[i] & filter_masks[i])) {
            return 1;
        }
    }
    return 0;
}

/* A standard data frame `t<id3><dlc><data>`: 1 when well formed. */
static int slcan_frame(const char *s, uint32_t n)
{
    if (n < 5u) {
        return 0;
    }
    int64_t id = hex_field(s + 1, 3);
    int dlc = hex_digit(s[4]);
    if (id < 0 || id > 0x7FF || dlc < 0 || dlc > TASR_CAN_MAX_DLC || n != 5u + 2u * (uint32_t)dlc) {
        return 0;
    }
    tasr_can_frame_t f;
    memset(&f, 0, sizeof f);
    f.arbitration_id = (uint32_t)id;
    f.dlc = (uint8_t)dlc;
    for (int i = 0; i < dlc; i++) {
        int64_t b = hex_field(s + 5 + 2 * i, 2);
        if (b < 0) {
            return 0;
        }
        f.data[i] = (uint8_t)b;
    }
    if (!accepted(f.arbitration_id) || can_head - can_tail >= CAN_RX_FIFO) {
        return 1; /* filtered, or the FIFO is full (bxCAN's overrun: the frame is lost) */
    }
    int64_t t = now_us();
    f.timestamp_us = t > 0 ? (uint64_t)t : 0u;
    can_fifo[can_head % CAN_RX_FIFO] = f;
    can_head++;
    return 1;
}

/* One Lawicel command; the answer is '\r' (done) or '\a' (refused). */
static void slcan_command(const char *s, uint32_t n)
{
    const char *answer = "\a";
    switch (n == 0u ? '\0' : s[0]) {
    case '\0':
        answer = "\r";
        break;
    case 'O':
    case 'L':
        can_open = 1;
        can_listen_only = s[0] == 'L';
        answer = "\r";
        break;
    case 'C':
        can_open = 0;
        answer = "\r";
        break;
    case 'S': /* bit rate: the emulated bus has the run's */
    case 's':
    case 'Z': /* timestamps: none are sent */
    case 'M': /* acceptance code and mask: the app's filters are applied */
    case 'm':
        answer = "\r";
        break;
    case 'V':
        answer = "V0101\r";
        break;
    case 'N':
        answer = "NTASR\r";
        break;
    case 'F':
        answer = "F00\r";
        break;
    case 't':
        answer = can_open && slcan_frame(s, n) ? "z\r" : "\a";
        break;
    case 'T': /* extended and remote frames: a classic 11-bit controller drops them */
    case 'r':
    case 'R':
        answer = can_open ? "z\r" : "\a";
        break;
    default:
        break;
    }
    put_str(USART2_BASE, answer);
}

void USART2_IRQHandler(void);
void USART2_IRQHandler(void)
{
    while (USART_SR(USART2_BASE) & USART_SR_RXNE) {
        char c = (char)USART_DR(USART2_BASE);
        if (c == '\r') {
            slcan_command(can_line, can_len);
            can_len = 0;
        } else if (c != '\n' && can_len < LINE_MAX) {
            can_line[can_len++] = c;
        }
    }
}

/* --- USART3: the bench line ------------------------------------------------------------------ */

static volatile int started;
static volatile int end_requested;
static volatile int64_t rtc_at_zero;
static volatile uint32_t phase_us;
static volatile uint32_t pending_phase_us;
static volatile uint32_t start_count; /* systick_count at the start */
static uint32_t systick_seen;
static char bench_line[LINE_MAX];
static uint32_t bench_len;

static int64_t decimal_field(const char **s)
{
    int64_t v = 0;
    while (**s >= '0' && **s <= '9') {
        v = v * 10 + (**s - '0');
        (*s)++;
    }
    return v;
}

static void bench_command(const char *s, uint32_t n)
{
    if (n == 0u) {
        return;
    }
    const char *p = s + 1;
    if (s[0] == 'G' && !started) {
        uint32_t phase = (uint32_t)decimal_field(&p);
        int64_t rtc = 0;
        if (*p == ',') {
            p++;
            for (int d; (d = hex_digit(*p)) >= 0; p++) {
                rtc = rtc * 16 + d;
            }
        }
        uint32_t pm = irq_save();
        SYST_RVR = BOARD_SYSTICK_RELOAD;
        SYST_CVR = 0u; /* the count restarts: the next wrap is a full period away */
        wrap_us = (int64_t)phase - (int64_t)PERIOD_US;
        cur_period_us = PERIOD_US;
        next_period_us = PERIOD_US;
        phase_us = phase;
        pending_phase_us = phase;
        rtc_at_zero = rtc;
        start_count = board_wait_count();
        started = 1;
        irq_restore(pm);
    } else if (s[0] == 'P') {
        pending_phase_us = (uint32_t)decimal_field(&p);
    } else if (s[0] == 'E') {
        end_requested = 1;

    } else if (s[0] == '?') {
        semihost_write0(can_open ? "B 1 " RT_SCENARIO "\n" : "B 0 " RT_SCENARIO "\n");
    }
}

void USART3_IRQHandler(void);
void USART3_IRQHandler(void)
{
    while (USART_SR(USART3_BASE) & USART_SR_RXNE) {
        char c = (char)USART_DR(USART3_BASE);
        if (c == '\r') {
            bench_command(bench_line, bench_len);
            bench_len = 0;
        } else if (c != '\n' && bench_len < LINE_MAX) {
            bench_line[bench_len++] = c;
        }
    }
}

/* --- the HAL ------------------------------------------------------------------------------- */

static uint64_t tick_us; /* the clock latched at the tick's start */

static uint64_t hal_micros(void *ctx)
{
    (void)ctx;
    return tick_us;
}

static size_t hal_uart_write(void *ctx, const uint8_t *data, size_t len)
{
    (void)ctx;
    for (size_t i = 0; i < len; i++) {
        put_byte(USART1_BASE, data[i]);
    }
    uart_tx_tick += (uint32_t)len;
    return len;
}

static size_t hal_uart_read(void *ctx, uint8_t *buf, size_t cap)
{
    (void)ctx;
    size_t n = 0;
    uint32_t head = uart_head;
    while (n < cap && uart_tail != head) {
        buf[n++] = uart_ring[uart_tail % UART_RX_RING];
        uart_tail++;
    }
    return n;
}

static int hal_can_send(void *ctx, uint32_t id, const uint8_t *data, uint8_t dlc)
{
    (void)ctx;
    static const char digits[] = "0123456789ABCDEF";
    if (!can_open || can_listen_only || id > 0x7FFu || dlc > TASR_CAN_MAX_DLC) {
        return 0; /* no bus: the mailbox refuses (the app counts it) */
    }
    char line[6 + 2 * TASR_CAN_MAX_DLC];
    unsigned n = 0;
    line[n++] = 't';
    line[n++] = digits[(id >> 8) & 0xFu];
    line[n++] = digits[(id >> 4) & 0xFu];
    line[n++] = digits[id & 0xFu];
    line[n++] = digits[dlc];
    for (unsigned i = 0; i < dlc; i++) {
        line[n++] = digits[data[i] >> 4];
        line[n++] = digits[data[i] & 0xFu];
    }
    line[n++] = '\r';
    uint32_t pm = irq_save(); /* one line: no answer of the receiver inside it */
    for (unsigned i = 0; i < n; i++) {
        put_byte(USART2_BASE, (uint8_t)line[i]);
    }
    irq_restore(pm);
    return 1;
}

static int hal_can_recv(void *ctx, tasr_can_frame_t *frame)
{
    (void)ctx;
    if (can_tail == can_head) {
        return 0;
    }
    *frame = can_fifo[can_tail % CAN_RX_FIFO];
    can_tail++;
    return 1;
}

static void hal_can_set_filters(void *ctx, const uint32_t *ids, const uint32_t *masks, size_t n)
{
    (void)ctx;
    uint32_t pm = irq_save();
    uint32_t k = n < CAN_MAX_FILTERS ? (uint32_t)n : CAN_MAX_FILTERS;
    for (uint32_t i = 0; i < k; i++) {
        filter_ids[i] = ids[i];
        filter_masks[i] = masks[i];
    }
    n_filters = k;
    irq_restore(pm);
}

static void hal_pwm_write(void *ctx, unsigned channel, uint16_t pulse_us)
{
    (void)ctx;
    board_pwm_write(channel, pulse_us);
}

static void hal_pwm_push(void *ctx)
{
    (void)ctx;
    board_pwm_push();
}

/* no persistent storage: as the firmware process, the signing time starts from the bench */
static const tasr_hal_t hal = {
    0, hal_micros, hal_uart_write, hal_uart_read, hal_can_send, hal_can_recv,
    hal_can_set_filters, hal_pwm_write, hal_pwm_push, 0, 0,
};

/* --- the run ------------------------------------------------------------------------------- */

static void report_end(void)
{
    const tasr_app_counters_t *c = &app.counters;
    bench_str("E");
    bench_i64(c->ticks);
    for (int i = 0; i < TASR_N_AGED; i++) {
        bench_i64(c->stale[i]);
    }
    bench_i64(c->failsafe_entries);
    bench_i64(c->degraded_entries);
    bench_i64(c->arm_refused);
    bench_i64(c->commands);
    bench_i64(c->saturated_ticks);
    bench_i64(c->uart_tx_dropped);
    bench_i64(c->can_tx_dropped);
    for (int i = 0; i < TASR_N_AGED; i++) {
        bench_i64(c->refused[i]);
    }
    bench_i64(c->overruns);
    bench_i64(c->watchdog_resets);
    bench_i64(c->detections);
    bench_i64(app.state);
    bench_str(" M");
    for (int i = 0; i < TASR_MAV_N_COUNTERS; i++) {
        bench_i64(app.rx.counters[i]);
    }
    bench_str(" C");
    for (int i = 0; i < TASR_CAN_N_COUNTERS; i++) {
        bench_i64(tasr_can_rx_total(&app.can_rx, (tasr_can_counter_t)i));
    }
    bench_i64((int64_t)uart_overrun);
    bench_end();
}

static void report_tick(uint32_t period, int64_t late_us, uint32_t counts, uint32_t missed)
{
    const tasr_app_report_t *r = &app.report;
    bench_str("K");
    bench_i64(period);
    bench_i64(r->state);
    bench_i64(late_us);
    bench_i64(counts);
    for (int i = 0; i < TASR_N_INPUTS; i++) {
        bench_i64(r->has_age[i] ? r->age_us[i] : -1);
    }
    bench_i64(uart_tx_tick);
    bench_i64(missed);
    bench_end();
    if (r->has_result) { /* the law's command: its six tau fields (the first of the struct) */
        bench_str("O");
        bench_i64(period);
        bench_i64(r->out.tau_u);
        bench_i64(r->out.tau_w);
        bench_i64(r->out.tau_r);
        bench_i64(r->out.tau_u_cmd);
        bench_i64(r->out.tau_w_cmd);
        bench_i64(r->out.tau_r_cmd);
        bench_end();
    }
    for (int i = 0; i < r->n_detections; i++) {
        const tasr_detection_t *d = &r->detections[i];
        bench_str("D");
        bench_i64(d->t_us);
        bench_i64(d->check);
        bench_i64(d->subject);
        bench_i64(d->state);
        bench_end();
    }
}

/* After a tick: a later phase stretches the next period by the difference. */
static void apply_phase(void)
{
    uint32_t want = pending_phase_us;
    if (want <= phase_us || want - phase_us >= PERIOD_US) {
        return; /* an earlier phase would skip a tick: the host sends none */
    }
    uint32_t stretched = PERIOD_US + (want - phase_us);
    uint32_t pm = irq_save();
    SYST_RVR = stretched * COUNTS_PER_US - 1u; /* loaded at the next wrap */
    next_period_us = stretched;
    irq_restore(pm);
    phase_us = want;
    bench_str("P"); /* the host resends a change it sees no record of */
    bench_i64(want);
    bench_end();
}

int main(void)
{
    (void)board_init();
    RCC_APB1ENR |= (1u << 17) | (1u << 18); /* USART2, USART3 */
    usart_init(USART1_BASE, BOARD_APB2_HZ, IRQ_USART1);
    usart_init(USART2_BASE, APB1_HZ, IRQ_USART2);
    usart_init(USART3_BASE, APB1_HZ, IRQ_USART3);
    semihost_write0("B 0 " RT_SCENARIO "\n");
    while (!started) {
        __asm__ volatile("wfi");
    }
    tick_us = 0u; /* boot at t = 0, as the firmware process's latched clock */
    if (tasr_app_init(&app, &rt_config, &hal) != 0) {
        semihost_write0("X app: configuration refused\n");
        board_exit(1);
    }
    tasr_app_start_rtc(&app, rtc_at_zero, 0);
    systick_seen = start_count;
    for (;;) {
        while (board_wait_count() == systick_seen && !end_requested) {
            __asm__ volatile("wfi");
        }
        if (end_requested) {
            break;
        }
        uint32_t count = board_wait_count();
        uint32_t missed = count - systick_seen - 1u; /* periods whose tick never ran */
        systick_seen = count;
        int64_t t = now_us();
        int64_t late = t - wrap_us;
        tick_us = t > 0 ? (uint64_t)t : 0u;
        uart_tx_tick = 0;
        uint32_t c0 = board_systick_value();
        tasr_app_tick(&app, &hal);
        uint32_t c1 = board_systick_value();
        uint32_t spans = board_wait_count() - count;
        uint32_t counts = spans * (BOARD_SYSTICK_RELOAD + 1u) + board_systick_elapsed(c0, c1);
        report_tick(count - start_count - 1u, late, counts, missed);
        apply_phase();
    }
    tasr_app_store_signing_time(&app, &hal);
    report_end(); /* in the pipe before QEMU exits: nothing is lost with it */
    board_exit(0);
    return 0;
}
