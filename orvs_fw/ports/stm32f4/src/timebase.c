#include "timebase.h"
#include "regs.h"

void SysTick_Handler(void);

static volatile uint32_t g_ms;         /* SysTick interrupts since init */
static uint32_t g_reload;              /* cycles per ms - 1 */
static uint32_t g_cyc_per_us;
static int g_dwt;

void SysTick_Handler(void)
{
    g_ms++;
}

void orvs_timebase_init(uint32_t core_hz)
{
    g_cyc_per_us = core_hz / 1000000u;
    g_reload = core_hz / 1000u - 1u;
    ORVS_REG(SYST_BASE, SYST_CSR_OFF) = 0u;
    ORVS_REG(SYST_BASE, SYST_RVR_OFF) = ORVS_VAL(SYST_RVR_RELOAD, g_reload);
    ORVS_REG(SYST_BASE, SYST_CVR_OFF) = 0u;
    ORVS_REG(SYST_BASE, SYST_CSR_OFF) = ORVS_MSK(SYST_CSR_ENABLE) | ORVS_MSK(SYST_CSR_TICKINT) |
                                        ORVS_MSK(SYST_CSR_CLKSOURCE);

    /* DWT: enable trace, start CYCCNT, and check it actually moves. */
    ORVS_REG(DCB_BASE, DCB_DEMCR_OFF) |= ORVS_MSK(DCB_DEMCR_TRCENA);
    ORVS_REG(DWT_BASE, DWT_CYCCNT_OFF) = 0u;
    ORVS_REG(DWT_BASE, DWT_CTRL_OFF) |= ORVS_MSK(DWT_CTRL_CYCCNTENA);
    uint32_t c0 = ORVS_REG(DWT_BASE, DWT_CYCCNT_OFF);
    for (volatile int i = 0; i < 16; i++) {
    }
    g_dwt = ORVS_REG(DWT_BASE, DWT_CYCCNT_OFF) != c0;
}

uint64_t orvs_time_us(void)
{
    uint32_t ms, val;
    /* Re-read if the millisecond ticked between the two reads. A pending SysTick
     * (COUNTFLAG) with interrupts masked is not counted: callers run in thread mode. */
    do {
        ms = g_ms;
        val = ORVS_REG(SYST_BASE, SYST_CVR_OFF);
    } while (ms != g_ms);
    uint32_t sub = (g_reload - val) / (g_cyc_per_us ? g_cyc_per_us : 1u);
    return (uint64_t)ms * 1000u + sub;
}

void orvs_wait_until_us(uint64_t t_us)
{
    while (orvs_time_us() < t_us) {
    }
}

uint32_t orvs_cycles(void)
{
    if (g_dwt) return ORVS_REG(DWT_BASE, DWT_CYCCNT_OFF);
    return (uint32_t)(orvs_time_us() * g_cyc_per_us);
}

uint32_t orvs_cycles_per_us(void)
{
    return g_cyc_per_us;
}

int orvs_cycles_from_dwt(void)
{
    return g_dwt;
}
