/* ARM semihosting, used only by the QEMU build (on the board without a debugger
 * a BKPT would fault): SYS_EXIT_EXTENDED ends QEMU with an exit code. */
#ifndef ORVS_STM32_SEMIHOST_H
#define ORVS_STM32_SEMIHOST_H

#include <stdint.h>

__attribute__((noreturn)) void orvs_semihost_exit(uint32_t code);

#endif
