/* Board support of the STM32F405 image (board.h): register writes only, no vendor HAL. */
#include "board.h"

#include "regs.h"

#define RCC_WAIT_LOOPS 100000u /* [iterations] ~5 ms at 16 MHz: HSE and PLL lock in < 2 ms */

static volatile uint32_t systick_count;
static uint16_t pwm_shadow[18];

void SysTick_Handler(void);
/* An image's own work at each SysTick (the real-time image's time base); none by default. */
__attribute__((weak)) void board_on_systick(void)
{
}

void SysTick_Handler(void)
{
    systick_count++;
    board_on_systick();
}

static int wait_flag(volatile uint32_t *reg, uint32_t mask)
{
    for (uint32_t i = 0; i < RCC_WAIT_LOOPS; i++) {
        if (*reg & mask) {
            return 1;
        }
    }
    return 0;
}

static int clock_init(void)
{
    RCC_CR |= RCC_CR_HSEON;
    if (!wait_flag(&RCC_CR, RCC_CR_HSERDY)) {
        return 0; /* no crystal: stay on HSI 16 MHz */
    }
    /* PLL: M = 8 (1 MHz in), N = 336, P = 2 (168 MHz), Q = 7 (48 MHz), source HSE */
    RCC_PLLCFGR = 8u | (336u << 6) | (0u << 16) | (1u << 22) | (7u << 24);
    RCC_CR |= RCC_CR_PLLON;
    if (!wait_flag(&RCC_CR, RCC_CR_PLLRDY)) {
        return 0;
    }
    FLASH_ACR = 5u | (1u << 8) | (1u << 9) | (1u << 10); /* 5 WS, prefetch, I- and D-cache */
    RCC_CFGR = (5u << 10) | (4u << 13);                  /* APB1 /4 = 42 MHz, APB2 /2 */
    RCC_CFGR |= 2u;                                      /* SYSCLK = PLL */
    return wait_flag(&RCC_CFGR, 2u << 2);                /* SWS = PLL */
}

static void gpio_af(int port, unsigned pin, unsigned af)
{
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << (2 * pin))) | (2u << (2 * pin));
    unsigned hi = pin >= 8;
    unsigned shift = 4 * (pin & 7u);
    GPIO_AFR(port, hi) = (GPIO_AFR(port, hi) & ~(0xFu << shift)) | (af << shift);
}

static void usart1_init(void)
{
    RCC_APB2ENR |= 1u << 4; /* USART1EN */
    gpio_af(PORT_A, 9, 7);
    gpio_af(PORT_A, 10, 7);
    /* USARTDIV = 84 MHz / (16 x 115200) = 45.57: mantissa 45, fraction 9/16 */
    USART1_BRR = (45u << 4) | 9u;
    USART1_CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE;
}

typedef struct {
    uint32_t base;
    uint32_t psc;       /* timer clock / 1 MHz - 1 */
    unsigned channels;  /* CH1..CHn used */
    int advanced;       /* TIM1, TIM8: BDTR.MOE gates the outputs */
} pwm_timer_t;

/* channel order of pwm.h: ESC 0-3, ankle 4-7, hip 8-11, knee 12-15, shell 16-17 */
static const pwm_timer_t timers[5] = {
    {TIM1_BASE, 167u, 4, 1},
    {TIM8_BASE, 167u, 4, 1},
    {TIM3_BASE, 83u, 4, 0},
    {TIM4_BASE, 83u, 4, 0},
    {TIM12_BASE, 83u, 2, 0},
};

static void pwm_init(void)
{
    RCC_AHB1ENR |= 0x1Fu;                          /* GPIOA..E */
    RCC_APB2ENR |= (1u << 0) | (1u << 1);          /* TIM1, TIM8 */
    RCC_APB1ENR |= (1u << 1) | (1u << 2) | (1u << 6); /* TIM3, TIM4, TIM12 */
    static const unsigned tim1_pins[4] = {9, 11, 13, 14};
    for (unsigned i = 0; i < 4; i++) {
        gpio_af(PORT_E, tim1_pins[i], 1);
        gpio_af(PORT_C, 6 + i, 3);
        gpio_af(PORT_D, 12 + i, 2);
    }
    gpio_af(PORT_B, 4, 2);
    gpio_af(PORT_B, 5, 2);
    gpio_af(PORT_B, 0, 2);
    gpio_af(PORT_B, 1, 2);
    gpio_af(PORT_B, 14, 9);
    gpio_af(PORT_B, 15, 9);
    for (unsigned t = 0; t < 5; t++) {
        uint32_t b = timers[t].base;
        TIM_PSC(b) = timers[t].psc;
        TIM_ARR(b) = 20000u - 1u; /* [us] 50 Hz */
        uint32_t oc = TIM_OC_PWM1_PRELOAD | (TIM_OC_PWM1_PRELOAD << 8);
        TIM_CCMR1(b) = oc;
        TIM_CCMR2(b) = timers[t].channels > 2 ? oc : 0u;
        TIM_CCER(b) = timers[t].channels > 2 ? 0x1111u : 0x0011u; /* CCxE */
        for (unsigned ch = 0; ch < timers[t].channels; ch++) {
            TIM_CCR(b, ch) = 0u; /* no pulse until the first frame */
        }
        if (timers[t].advanced) {
            TIM_BDTR(b) = TIM_BDTR_MOE;
        }
        TIM_EGR(b) = TIM_EGR_UG; /* load PSC and ARR */
        TIM_CR1(b) = TIM_CR1_ARPE | TIM_CR1_CEN;
    }
}

int board_init(void)
{
    int pll = clock_init();
    usart1_init();
    pwm_init();
    SYST_RVR = BOARD_SYSTICK_RELOAD;
    SYST_CVR = 0u;
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CLKSOURCE;
    return pll;
}

uint32_t board_wait_tick(void)
{
    uint32_t seen = systick_count;
    while (systick_count == seen) {
        __asm__ volatile("wfi");
    }
    return systick_count;
}

uint32_t board_wait_count(void)
{
    return systick_count;
}

uint32_t board_systick_value(void)
{
    return SYST_CVR;
}

uint32_t board_systick_elapsed(uint32_t start, uint32_t end)
{
    return start >= end ? start - end : start + BOARD_SYSTICK_RELOAD + 1u - end;
}

void board_uart_write(const char *s)
{
    for (; *s != '\0'; s++) {
        while (!(USART1_SR & USART_SR_TXE)) {
        }
        USART1_DR = (uint8_t)*s;
    }
}

void board_uart_write_u32(uint32_t v)
{
    char buf[11];
    int i = 10;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0u);
    board_uart_write(&buf[i]);
}

void board_uart_write_hex(uint32_t v)
{
    static const char digits[] = "0123456789abcdef";
    char buf[11] = "0x";
    for (int i = 0; i < 8; i++) {
        buf[2 + i] = digits[(v >> (28 - 4 * i)) & 0xFu];
    }
    buf[10] = '\0';
    board_uart_write(buf);
}

void board_pwm_write(unsigned channel, uint16_t pulse_us)
{
    if (channel < 18u) {
        pwm_shadow[channel] = pulse_us;
    }
}

void board_pwm_push(void)
{
    unsigned ch = 0;
    for (unsigned t = 0; t < 5; t++) {
        for (unsigned k = 0; k < timers[t].channels; k++) {
            TIM_CCR(timers[t].base, k) = pwm_shadow[ch++];
        }
    }
}

void board_exit(int status)
{
#ifdef TASR_QEMU_EXIT
    /* semihosting SYS_EXIT_EXTENDED: (ADP_Stopped_ApplicationExit, status) */
    volatile uint32_t block[2] = {0x20026u, (uint32_t)status};
    register uint32_t r0 __asm__("r0") = 0x20u;
    register volatile uint32_t *r1 __asm__("r1") = block;
    __asm__ volatile("bkpt 0xAB" : : "r"(r0), "r"(r1) : "memory");
#else
    (void)status;
#endif
    for (;;) {
        __asm__ volatile("wfi");
    }
}
