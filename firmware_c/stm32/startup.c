/* Reset and the vector table of the STM32F405 (16 core exceptions + 82 interrupts). */
#include <stdint.h>

#include "regs.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _sccm, _eccm, _estack;
int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
/* the USARTs' interrupts: the real-time image's receive rings (weak: unused elsewhere) */
void USART1_IRQHandler(void) __attribute__((weak, alias("Default_Handler")));
void USART2_IRQHandler(void) __attribute__((weak, alias("Default_Handler")));
void USART3_IRQHandler(void) __attribute__((weak, alias("Default_Handler")));

#define N_IRQ 82 /* STM32F405 interrupt lines */

void Default_Handler(void)
{
    for (;;) { /* an unexpected exception: stop here for the debugger */
    }
}

void Reset_Handler(void)
{
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0;
    }
    for (uint32_t *dst = &_sccm; dst < &_eccm;) {
        *dst++ = 0;
    }
    /* the FPU on (CP10, CP11 full access): the ABI is hard-float, the control path uses
     * no floating point (checked), the HAL edge may */
    SCB_CPACR |= 0xFu << 20;
    (void)main();
    for (;;) {
    }
}

typedef void (*vector_t)(void);

__attribute__((section(".isr_vector"), used)) static const vector_t vectors[16 + N_IRQ] = {
    (vector_t)(uintptr_t)&_estack, /* initial main stack pointer */
    Reset_Handler,
    Default_Handler, /* NMI */
    Default_Handler, /* HardFault */
    Default_Handler, /* MemManage */
    Default_Handler, /* BusFault */
    Default_Handler, /* UsageFault */
    0, 0, 0, 0,      /* reserved */
    Default_Handler, /* SVCall */
    Default_Handler, /* DebugMonitor */
    0,               /* reserved */
    Default_Handler, /* PendSV */
    SysTick_Handler,
    [16 ... 16 + IRQ_USART1 - 1] = Default_Handler,
    [16 + IRQ_USART1] = USART1_IRQHandler,
    [16 + IRQ_USART2] = USART2_IRQHandler,
    [16 + IRQ_USART3] = USART3_IRQHandler,
    [16 + IRQ_USART3 + 1 ... 16 + N_IRQ - 1] = Default_Handler,
};
