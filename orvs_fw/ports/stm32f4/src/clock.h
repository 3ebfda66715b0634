/* System clock: 168 MHz from the 8 MHz HSE through the PLL, every wait bounded.
 * Fallbacks, in order: PLL from HSI (still 168 MHz, HSI's +/-1 % accuracy), then
 * HSI directly (16 MHz). Anything but HSE+PLL sets ORVS_ST_CLOCK_FALLBACK. */
#ifndef ORVS_STM32_CLOCK_H
#define ORVS_STM32_CLOCK_H

#include <stdint.h>

typedef enum { ORVS_CLK_HSE_PLL = 0, ORVS_CLK_HSI_PLL = 1, ORVS_CLK_HSI = 2 } orvs_clk_source_t;

typedef struct {
    uint32_t sysclk_hz;   /* = HCLK (AHB /1) */
    uint32_t pclk1_hz;    /* APB1: USART2, TIM2 (timer clock x2 when prescaled) */
    uint32_t pclk2_hz;    /* APB2: SPI1 */
    uint32_t tim2_hz;     /* TIM2 counter clock */
    uint32_t status;      /* ORVS_ST_CLOCK_FALLBACK or 0 */
    uint8_t source;       /* orvs_clk_source_t */
    uint8_t hse_timeout;  /* 1 if HSERDY never came */
    uint8_t pll_timeout;  /* 1 if PLLRDY never came */
    uint8_t switch_failed;/* 1 if SWS never showed the PLL or flash latency did not stick */
} orvs_clock_t;

/* Bring the clock up; fills *clk. Never blocks longer than the timeouts (about
 * 50 ms each at the 16 MHz reset clock). */
void orvs_clock_init(orvs_clock_t *clk);

#endif
