/* Board support of the STM32F405 image: clock tree, SysTick at 50 Hz, USART1, TIM PWM.
 *
 * The clock: HSE 8 MHz -> PLL (M 8, N 336, P 2, Q 7) -> SYSCLK 168 MHz, AHB 168 MHz,
 * APB1 42 MHz (timers 84 MHz), APB2 84 MHz (timers 168 MHz), flash 5 wait states. The PWM
 * timers count at 1 MHz with a 20,000 us period (firmware_py/stm32/pwm.py TIMERS):
 *
 *     TIM1  ch 1-4  ESC 1-4       PE9 PE11 PE13 PE14  AF1   APB2, PSC 167
 *     TIM8  ch 1-4  ankle 1-4     PC6 PC7 PC8 PC9     AF3   APB2, PSC 167
 *     TIM3  ch 1-4  hip 1-4       PB4 PB5 PB0 PB1     AF2   APB1, PSC 83
 *     TIM4  ch 1-4  knee 1-4      PD12 PD13 PD14 PD15 AF2   APB1, PSC 83
 *     TIM12 ch 1-2  shells        PB14 PB15           AF9   APB1, PSC 83
 *
 * USART1 (PA9 TX, PA10 RX, AF7) carries the Jetson's MAVLink at 115200 baud 8N1.
 */
#ifndef TASR_STM32_BOARD_H
#define TASR_STM32_BOARD_H

#include <stdint.h>

#define BOARD_SYSCLK_HZ 168000000u /* [Hz] */
#define BOARD_APB2_HZ 84000000u    /* [Hz] USART1 kernel clock */
#define BOARD_TICK_HZ 50u          /* [Hz] the control tick */
#define BOARD_UART_BAUD 115200u    /* [bit/s] */
#define BOARD_SYSTICK_RELOAD (BOARD_SYSCLK_HZ / BOARD_TICK_HZ - 1u) /* 3,359,999 < 2^24 */

/* Clock tree, GPIO, USART1, timers, SysTick. Returns 1 when the PLL locked, 0 when it
 * timed out (the clock then stays on HSI; the caller reports it). */
int board_init(void);

/* Sleep (WFI) until the next SysTick; return the number of SysTick interrupts so far. */
uint32_t board_wait_tick(void);

/* The number of SysTick interrupts so far (no wait). */
uint32_t board_wait_count(void);

/* Called from the SysTick interrupt after the count (weak, empty unless an image has one). */
void board_on_systick(void);

/* SysTick's current value: counts down from BOARD_SYSTICK_RELOAD at SYSCLK. */
uint32_t board_systick_value(void);

/* SysTick counts between two readings within one period (it counts down). */
uint32_t board_systick_elapsed(uint32_t start, uint32_t end);

/* USART1, blocking on TXE. */
void board_uart_write(const char *s);
void board_uart_write_u32(uint32_t v);
void board_uart_write_hex(uint32_t v);

/* Stage a pulse width [us] on a PWM channel (0..17); board_pwm_push writes the 18 compare
 * registers together (preloaded: they take effect at the next update event). */
void board_pwm_write(unsigned channel, uint16_t pulse_us);
void board_pwm_push(void);

/* End the run: the semihosting exit under QEMU (TASR_QEMU_EXIT), else sleep forever. */
void board_exit(int status);

#endif /* TASR_STM32_BOARD_H */
