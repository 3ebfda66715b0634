/* Independent watchdog: LSI (~32 kHz) / 64, reload 500 -> about 1 s. The main loop
 * kicks it once per iteration (10 ms); the flash erase kicks it from RAM. Frozen
 * while a debugger halts the core, so stepping does not reset the board. */
#ifndef ORVS_STM32_IWDG_H
#define ORVS_STM32_IWDG_H

/* Returns 1 if the last reset was caused by the watchdog (and clears the flags). */
int orvs_iwdg_start(void);
void orvs_iwdg_kick(void);

#endif
