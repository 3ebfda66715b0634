/* ARM semihosting, used only by the QEMU build (on the board without a debugger
 * a BKPT would fault): SYS_EXIT_EXTENDED ends QEMU with an exit code. */
#ifndef ORVS_STM32_SEMIHOST_H
#define ORVS_STM32_SEMIHOST_H

#include <stdint.h>

__attribute__((noreturn)) void orvs_semihost_exit(uint32_t code);

/* SYS_GET_CMDLINE: QEMU's -append string into buf (NUL-terminated); 0 or -1. */
int orvs_semihost_cmdline(char *buf, uint32_t cap);

/* Value of "key=N" in the command line, or dflt. */
uint32_t orvs_semihost_arg(const char *cmdline, const char *key, uint32_t dflt);

#endif
