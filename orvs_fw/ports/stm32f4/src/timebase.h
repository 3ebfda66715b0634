/* Time since boot from SysTick (1 ms interrupt + the counter for microseconds),
 * and a cycle counter for budgets: DWT CYCCNT where it counts (the board), else
 * SysTick-derived (QEMU, which does not model the DWT). */
#ifndef ORVS_STM32_TIMEBASE_H
#define ORVS_STM32_TIMEBASE_H

#include <stdint.h>

/* core_hz: the clock SysTick counts (processor clock). */
void orvs_timebase_init(uint32_t core_hz);

uint64_t orvs_time_us(void);

/* Busy-wait until orvs_time_us() >= t_us (feeds nothing; callers keep waits short). */
void orvs_wait_until_us(uint64_t t_us);

/* Free-running cycle count at core_hz (wraps at 2^32: use differences). */
uint32_t orvs_cycles(void);
uint32_t orvs_cycles_per_us(void);
/* 1 if orvs_cycles() comes from the DWT, 0 if it is derived from SysTick. */
int orvs_cycles_from_dwt(void);

#endif
