#include "iwdg.h"
#include "regs.h"

#define W(off) ORVS_REG(IWDG_BASE, off)
#define IWDG_WAIT 100000u

int orvs_iwdg_start(void)
{
    int was_wdg = (ORVS_REG(RCC_BASE, RCC_CSR_OFF) & ORVS_MSK(RCC_CSR_WDGRSTF)) != 0u;
    ORVS_REG(RCC_BASE, RCC_CSR_OFF) |= ORVS_MSK(RCC_CSR_RMVF);
    ORVS_REG(DBG_BASE, DBG_DBGMCU_APB1_FZ_OFF) |= ORVS_MSK(DBG_DBGMCU_APB1_FZ_DBG_IWDEG_STOP);
    W(IWDG_KR_OFF) = 0xCCCCu;                 /* start (also starts the LSI) */
    W(IWDG_KR_OFF) = 0x5555u;                 /* unlock PR / RLR */
    W(IWDG_PR_OFF) = ORVS_VAL(IWDG_PR_PR, 4u);            /* /64 */
    W(IWDG_RLR_OFF) = ORVS_VAL(IWDG_RLR_RL, 500u);
    for (uint32_t i = 0; i < IWDG_WAIT; i++) {
        if ((W(IWDG_SR_OFF) & (ORVS_MSK(IWDG_SR_PVU) | ORVS_MSK(IWDG_SR_RVU))) == 0u) break;
    }
    W(IWDG_KR_OFF) = 0xAAAAu;
    return was_wdg;
}

void orvs_iwdg_kick(void)
{
    W(IWDG_KR_OFF) = 0xAAAAu;
}
