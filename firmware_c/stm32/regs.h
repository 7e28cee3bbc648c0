/* The few STM32F405 registers the board code touches (RM0090; PM0214 for the core). */
#ifndef TASR_STM32_REGS_H
#define TASR_STM32_REGS_H

#include <stdint.h>

#define REG32(addr) (*(volatile uint32_t *)(addr))

/* core: SysTick, SCB */
#define SYST_CSR REG32(0xE000E010u)   /* SysTick control and status */
#define SYST_RVR REG32(0xE000E014u)   /* reload value (24 bits) */
#define SYST_CVR REG32(0xE000E018u)   /* current value (counts down) */
#define SCB_CPACR REG32(0xE000ED88u)  /* coprocessor access: CP10, CP11 = FPU */
#define SYST_CSR_ENABLE (1u << 0)
#define SYST_CSR_TICKINT (1u << 1)
#define SYST_CSR_CLKSOURCE (1u << 2) /* the processor clock */
#define SCB_ICSR REG32(0xE000ED04u)  /* interrupt control and state */
#define SCB_ICSR_PENDSTSET (1u << 26) /* SysTick pending */
#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (uint32_t)(n)) /* interrupt set-enable */

/* RCC, FLASH */
#define RCC_BASE 0x40023800u
#define RCC_CR REG32(RCC_BASE + 0x00u)
#define RCC_PLLCFGR REG32(RCC_BASE + 0x04u)
#define RCC_CFGR REG32(RCC_BASE + 0x08u)
#define RCC_AHB1ENR REG32(RCC_BASE + 0x30u)
#define RCC_APB1ENR REG32(RCC_BASE + 0x40u)
#define RCC_APB2ENR REG32(RCC_BASE + 0x44u)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define FLASH_ACR REG32(0x40023C00u)

/* GPIO: MODER, AFRL, AFRH per port */
#define GPIO_BASE(port) (0x40020000u + 0x400u * (uint32_t)(port))
#define GPIO_MODER(port) REG32(GPIO_BASE(port) + 0x00u)
#define GPIO_AFR(port, hi) REG32(GPIO_BASE(port) + 0x20u + 4u * (uint32_t)(hi))
enum { PORT_A, PORT_B, PORT_C, PORT_D, PORT_E };

/* USART1 (APB2) */
#define USART1_BASE 0x40011000u
#define USART1_SR REG32(USART1_BASE + 0x00u)
#define USART1_DR REG32(USART1_BASE + 0x04u)
#define USART1_BRR REG32(USART1_BASE + 0x08u)
#define USART1_CR1 REG32(USART1_BASE + 0x0Cu)
#define USART_SR_TXE (1u << 7)
#define USART_SR_RXNE (1u << 5)
#define USART_CR1_RXNEIE (1u << 5)

/* any USART by base: USART2 and USART3 on APB1 (the real-time image's SLCAN and bench) */
#define USART2_BASE 0x40004400u
#define USART3_BASE 0x40004800u
#define USART_SR(b) REG32((b) + 0x00u)
#define USART_DR(b) REG32((b) + 0x04u)
#define USART_BRR(b) REG32((b) + 0x08u)
#define USART_CR1(b) REG32((b) + 0x0Cu)
#define IRQ_USART1 37u /* NVIC lines (RM0090 table 61) */
#define IRQ_USART2 38u
#define IRQ_USART3 39u
#define USART_CR1_UE (1u << 13)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RE (1u << 2)

/* general-purpose and advanced timers: the same register offsets */
#define TIM1_BASE 0x40010000u
#define TIM8_BASE 0x40010400u
#define TIM3_BASE 0x40000400u
#define TIM4_BASE 0x40000800u
#define TIM12_BASE 0x40001800u
#define TIM_CR1(t) REG32((t) + 0x00u)
#define TIM_EGR(t) REG32((t) + 0x14u)
#define TIM_CCMR1(t) REG32((t) + 0x18u)
#define TIM_CCMR2(t) REG32((t) + 0x1Cu)
#define TIM_CCER(t) REG32((t) + 0x20u)
#define TIM_PSC(t) REG32((t) + 0x28u)
#define TIM_ARR(t) REG32((t) + 0x2Cu)
#define TIM_CCR(t, ch) REG32((t) + 0x34u + 4u * (uint32_t)(ch)) /* ch 0..3 */
#define TIM_BDTR(t) REG32((t) + 0x44u)
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_EGR_UG (1u << 0)
#define TIM_BDTR_MOE (1u << 15)
#define TIM_OC_PWM1_PRELOAD 0x68u /* OCxM = 110 (PWM mode 1), OCxPE: one CCMR byte */

#endif /* TASR_STM32_REGS_H */
