/* The STM32F405 golden-vector image: the control law, the allocation and the PWM frame of
 * every tick of a compiled-in vector table, paced by SysTick at 50 Hz, outputs written to
 * the timers, and a report over USART1:
 *
 *     law_fnv  FNV-1a 32 over each tick's out.*, next.* and sat.* (the golden vectors'
 *              expected columns, int32 little-endian, in the CSV's order)
 *     pwm_fnv  FNV-1a 32 over each tick's 18 pulses (uint16 LE) and achieved tau (int32 LE)
 *     cycles   SysTick counts (168 MHz) per tick for the law and for allocation + PWM
 *
 * The host (tests/firmware_c/test_c_stm32.py) computes both checksums with the Python
 * firmware and compares. Ideal actuators: the LESO gets the saturated tau, as the vectors;
 * the allocation (allocate_q) and the PWM frame run on it beside, to the timers.
 */
#include <stdint.h>

#include "board.h"
#include "target_data.h"
#include "tasr/allocation.h"
#include "tasr/control.h"
#include "tasr/pwm.h"

#define FNV_OFFSET 0x811C9DC5u /* FNV-1a 32 offset basis */
#define FNV_PRIME 0x01000193u

static tasr_control_state_t law_state;
static uint32_t alloc_counters[TASR_ALLOC_N_SAT];
static uint32_t pwm_counters[TASR_PWM_N_SAT];

/* The outputs of one tick in the golden vectors' column order (out.tau_u .. out.s). */
static void out_words(const tasr_control_out_t *o, int32_t w[30])
{
    const int32_t v[30] = {
        o->tau_u,   o->tau_w,   o->tau_r, o->tau_u_cmd, o->tau_w_cmd, o->tau_r_cmd,
        o->x_e,     o->y_e,     o->z_e,   o->theta_e,   o->x_bar,     o->u_d,
        o->r_d,     o->w_d,     o->u_d_dot, o->r_d_dot, o->w_d_dot,   o->td_u_v1,
        o->td_r_v1, o->z1u,     o->z2u,   o->z3u,       o->z1r,       o->z2r,
        o->z3r,     o->z1w,     o->z2w,   o->z3w,       o->theta,     o->s,
    };
    for (int i = 0; i < 30; i++) {
        w[i] = v[i];
    }
}

static uint32_t fnv_word(uint32_t h, uint32_t w, int bytes)
{
    for (int i = 0; i < bytes; i++) {
        h = (h ^ ((w >> (8 * i)) & 0xFFu)) * FNV_PRIME;
    }
    return h;
}

typedef struct {
    uint32_t min;
    uint32_t max;
    uint64_t sum;
} stats_t;

static void stats_add(stats_t *s, uint32_t v)
{
    s->min = v < s->min ? v : s->min;
    s->max = v > s->max ? v : s->max;
    s->sum += v;
}

static void report_stats(const char *name, const stats_t *s, uint32_t n)
{
    board_uart_write(" ");
    board_uart_write(name);
    board_uart_write("_min=");
    board_uart_write_u32(s->min);
    board_uart_write(" ");
    board_uart_write(name);
    board_uart_write("_mean=");
    board_uart_write_u32((uint32_t)(s->sum / n));
    board_uart_write(" ");
    board_uart_write(name);
    board_uart_write("_max=");
    board_uart_write_u32(s->max);
}

int main(void)
{
    int pll = board_init();
    board_uart_write("tasr-fw stm32f405: golden-vector check, ");
    board_uart_write_u32(TARGET_N_TICKS);
    board_uart_write(" ticks, " TARGET_CONTROLLER "\r\n");
    board_uart_write(pll ? "clock: PLL 168 MHz\r\n"
                         : "clock: PLL not locked (RCC not answering), SysTick at 168 MHz\r\n");

    uint32_t law_fnv = FNV_OFFSET;
    uint32_t pwm_fnv = FNV_OFFSET;
    stats_t law = {UINT32_MAX, 0, 0};
    stats_t act = {UINT32_MAX, 0, 0};
    uint32_t interrupts = 0;
    for (uint32_t k = 0; k < TARGET_N_TICKS; k++) {
        interrupts = board_wait_tick();
        const int32_t *row = target_inputs[k];
        uint32_t t0 = board_systick_value();
        tasr_meas_q_t m = {(int64_t)(uint32_t)row[0], row[1], row[2], row[3], row[4],
                           row[5], row[6], row[7], {0, 0, 0}};
        tasr_ref_q_t r = {(int64_t)(uint32_t)row[0], row[8],  row[9],  row[10], row[11],
                          row[12], row[13], row[14], row[15], row[16], row[17]};
        tasr_control_out_t out;
        tasr_law_tick(&target_law_params, &law_state, &m, &r, &out);
        uint32_t t1 = board_systick_value();
        tasr_allocation_t alloc;
        uint16_t pulses[TASR_PWM_CHANNELS];
        tasr_allocate(&target_alloc_params, out.tau_u, out.tau_w, out.tau_r, alloc_counters,
                      &alloc);
        tasr_pwm_frame(&target_pwm_params, alloc.F_q, alloc.gamma_q, TASR_PWM_RUN, pwm_counters,
                       pulses);
        for (unsigned ch = 0; ch < TASR_PWM_CHANNELS; ch++) {
            board_pwm_write(ch, pulses[ch]);
        }
        board_pwm_push();
        uint32_t t2 = board_systick_value();
        stats_add(&law, board_systick_elapsed(t0, t1));
        stats_add(&act, board_systick_elapsed(t1, t2));

        /* the vectors' expected columns: out.* (control.h order), next.*, sat.* */
        int32_t o[30];
        out_words(&out, o);
        for (int i = 0; i < 30; i++) {
            law_fnv = fnv_word(law_fnv, (uint32_t)o[i], 4);
        }
        const tasr_control_state_t *s = &law_state;
        const int32_t next[13] = {s->leso_u.z1, s->leso_u.z2, s->leso_u.z3, s->leso_r.z1,
                                  s->leso_r.z2, s->leso_r.z3, s->leso_w.z1, s->leso_w.z2,
                                  s->leso_w.z3, s->td_u.v1,   s->td_u.v2,   s->td_r.v1,
                                  s->td_r.v2};
        for (int i = 0; i < 13; i++) {
            law_fnv = fnv_word(law_fnv, (uint32_t)next[i], 4);
        }
        for (int i = 0; i < TASR_N_SAT; i++) {
            law_fnv = fnv_word(law_fnv, s->sat[i], 4);
        }
        for (unsigned ch = 0; ch < TASR_PWM_CHANNELS; ch++) {
            pwm_fnv = fnv_word(pwm_fnv, pulses[ch], 2);
        }
        pwm_fnv = fnv_word(pwm_fnv, (uint32_t)alloc.tau_u_q, 4);
        pwm_fnv = fnv_word(pwm_fnv, (uint32_t)alloc.tau_w_q, 4);
        pwm_fnv = fnv_word(pwm_fnv, (uint32_t)alloc.tau_r_q, 4);
    }

    board_uart_write("result ticks=");
    board_uart_write_u32(TARGET_N_TICKS);
    board_uart_write(" law_fnv=");
    board_uart_write_hex(law_fnv);
    board_uart_write(" pwm_fnv=");
    board_uart_write_hex(pwm_fnv);
    board_uart_write(" systick_interrupts=");
    board_uart_write_u32(interrupts);
    board_uart_write("\r\ncycles");
    report_stats("law", &law, TARGET_N_TICKS);
    report_stats("actuators", &act, TARGET_N_TICKS);
    board_uart_write(" reload=");
    board_uart_write_u32(BOARD_SYSTICK_RELOAD);
    board_uart_write("\r\ndone\r\n");
    board_exit(0);
    return 0;
}
