#include "clock.h"
#include "regs.h"
#include "orvs/status.h"

#define HSE_HZ 8000000u
#define HSI_HZ 16000000u
/* Loop iterations; each is a few cycles at 16 MHz, so about 50 ms. HSE crystals
 * start in ~2 ms, the PLL locks in ~0.2 ms: generous, yet never a hang. */
#define CLK_TIMEOUT 200000u

#define RCC(off) ORVS_REG(RCC_BASE, off)

static int wait_set(uint32_t off, uint32_t mask, uint32_t value)
{
    for (uint32_t i = 0; i < CLK_TIMEOUT; i++) {
        if ((RCC(off) & mask) == value) return 1;
    }
    return 0;
}

/* PLL: VCO in = src / M = 1 MHz, VCO = 336 MHz, SYSCLK = VCO / 2 = 168 MHz,
 * 48 MHz domain = VCO / 7. */
static int start_pll(uint32_t src_hz, uint32_t src_hse)
{
    RCC(RCC_CR_OFF) &= ~ORVS_MSK(RCC_CR_PLLON);
    (void)wait_set(RCC_CR_OFF, ORVS_MSK(RCC_CR_PLLRDY), 0u);
    RCC(RCC_PLLCFGR_OFF) = ORVS_VAL(RCC_PLLCFGR_PLLM, src_hz / 1000000u) |
                           ORVS_VAL(RCC_PLLCFGR_PLLN, 336u) |
                           ORVS_VAL(RCC_PLLCFGR_PLLP, 0u) |  /* 00 = /2 */
                           ORVS_VAL(RCC_PLLCFGR_PLLSRC, src_hse) |
                           ORVS_VAL(RCC_PLLCFGR_PLLQ, 7u);
    RCC(RCC_CR_OFF) |= ORVS_MSK(RCC_CR_PLLON);
    return wait_set(RCC_CR_OFF, ORVS_MSK(RCC_CR_PLLRDY), ORVS_MSK(RCC_CR_PLLRDY));
}

static void use_hsi_direct(orvs_clock_t *clk)
{
    RCC(RCC_CFGR_OFF) = ORVS_VAL(RCC_CFGR_SW, 0u);    /* HSI, all prescalers /1 */
    (void)wait_set(RCC_CFGR_OFF, ORVS_MSK(RCC_CFGR_SWS), ORVS_VAL(RCC_CFGR_SWS, 0u));
    RCC(RCC_CR_OFF) &= ~ORVS_MSK(RCC_CR_PLLON);
    ORVS_REG(FLASH_BASE, FLASH_ACR_OFF) = ORVS_MSK(FLASH_ACR_ICEN) | ORVS_MSK(FLASH_ACR_DCEN) |
                                          ORVS_MSK(FLASH_ACR_PRFTEN);  /* 0 wait states */
    clk->source = ORVS_CLK_HSI;
    clk->sysclk_hz = HSI_HZ;
    clk->pclk1_hz = HSI_HZ;
    clk->pclk2_hz = HSI_HZ;
    clk->tim2_hz = HSI_HZ;
}

void orvs_clock_init(orvs_clock_t *clk)
{
    clk->hse_timeout = 0;
    clk->pll_timeout = 0;
    clk->switch_failed = 0;

    RCC(RCC_CR_OFF) |= ORVS_MSK(RCC_CR_HSION);
    (void)wait_set(RCC_CR_OFF, ORVS_MSK(RCC_CR_HSIRDY), ORVS_MSK(RCC_CR_HSIRDY));

    RCC(RCC_CR_OFF) |= ORVS_MSK(RCC_CR_HSEON);
    uint32_t src_hse = (uint32_t)wait_set(RCC_CR_OFF, ORVS_MSK(RCC_CR_HSERDY), ORVS_MSK(RCC_CR_HSERDY));
    if (!src_hse) {
        clk->hse_timeout = 1;
        RCC(RCC_CR_OFF) &= ~ORVS_MSK(RCC_CR_HSEON);
    }

    if (!start_pll(src_hse ? HSE_HZ : HSI_HZ, src_hse)) {
        clk->pll_timeout = 1;
        use_hsi_direct(clk);
        clk->status = ORVS_ST_CLOCK_FALLBACK;
        return;
    }

    /* 168 MHz at 3.3 V needs 5 wait states (RM0090 table 10); read back: if the
     * latency did not stick, running at 168 MHz would read garbage from flash. */
    uint32_t acr = ORVS_VAL(FLASH_ACR_LATENCY, 5u) | ORVS_MSK(FLASH_ACR_PRFTEN) |
                   ORVS_MSK(FLASH_ACR_ICEN) | ORVS_MSK(FLASH_ACR_DCEN);
    ORVS_REG(FLASH_BASE, FLASH_ACR_OFF) = acr;
    if ((ORVS_REG(FLASH_BASE, FLASH_ACR_OFF) & ORVS_MSK(FLASH_ACR_LATENCY)) !=
        ORVS_VAL(FLASH_ACR_LATENCY, 5u)) {
        clk->switch_failed = 1;
        use_hsi_direct(clk);
        clk->status = ORVS_ST_CLOCK_FALLBACK;
        return;
    }

    /* AHB /1, APB1 /4 (42 MHz, max 42), APB2 /2 (84 MHz, max 84), then SYSCLK = PLL. */
    RCC(RCC_CFGR_OFF) = ORVS_VAL(RCC_CFGR_HPRE, 0u) | ORVS_VAL(RCC_CFGR_PPRE1, 5u) |
                        ORVS_VAL(RCC_CFGR_PPRE2, 4u) | ORVS_VAL(RCC_CFGR_SW, 2u);
    if (!wait_set(RCC_CFGR_OFF, ORVS_MSK(RCC_CFGR_SWS), ORVS_VAL(RCC_CFGR_SWS, 2u))) {
        clk->switch_failed = 1;
        use_hsi_direct(clk);
        clk->status = ORVS_ST_CLOCK_FALLBACK;
        return;
    }
    clk->source = src_hse ? ORVS_CLK_HSE_PLL : ORVS_CLK_HSI_PLL;
    clk->sysclk_hz = 168000000u;
    clk->pclk1_hz = 42000000u;
    clk->pclk2_hz = 84000000u;
    clk->tim2_hz = 84000000u;   /* APB1 prescaled: timers run at 2 x PCLK1 */
    clk->status = src_hse ? 0u : ORVS_ST_CLOCK_FALLBACK;
}
