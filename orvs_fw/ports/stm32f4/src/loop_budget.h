/* The main loop's time budget: each iteration (acquire a frame, process it, send,
 * serve input) must finish inside ORVS_LOOP_PERIOD_US; the rest of the slot is
 * idle. Busy time is measured in cycles (DWT on the board, SysTick-derived in
 * QEMU); an iteration over budget is an overrun, counted and reported in
 * ORVS_STATUS.overruns (with the red LED), and load = busy / budget in %. */
#ifndef ORVS_STM32_LOOP_BUDGET_H
#define ORVS_STM32_LOOP_BUDGET_H

#include <stdint.h>

#ifndef ORVS_LOOP_PERIOD_US
#define ORVS_LOOP_PERIOD_US 10000u   /* 100 frames/s: twice the thesis's 50 Hz */
#endif

typedef struct {
    uint32_t budget_cycles;
    uint32_t start;          /* cycle count at the start of this iteration */
    uint32_t worst_cycles;   /* longest iteration since boot */
    uint32_t overruns;
    float load_percent;      /* last iteration, smoothed */
} orvs_loop_budget_t;

void orvs_loop_budget_init(orvs_loop_budget_t *lb, uint32_t cycles_per_us, uint32_t period_us);
void orvs_loop_budget_start(orvs_loop_budget_t *lb);
/* End of the busy part; returns 1 if this iteration overran. */
int orvs_loop_budget_end(orvs_loop_budget_t *lb);

#endif
