/* Faults are reported, never silent: the fault handlers (and any unexpected
 * interrupt) send MAVLink STATUSTEXT (severity CRITICAL) with the stacked PC, LR,
 * xPSR and the fault status registers, polled on the USART, then reset the MCU
 * (the QEMU build exits through semihosting with code 3 instead). At boot, a
 * reset caused by the watchdog is reported the same way. */
#ifndef ORVS_STM32_FAULT_H
#define ORVS_STM32_FAULT_H

#include <stdint.h>

/* MAVLink ids to report with (the app's). */
void orvs_fault_init(uint8_t sysid, uint8_t compid);

/* Send one STATUSTEXT now, polled with interrupts off (fault context only). */
void orvs_fault_text(uint8_t severity, const char *text);
/* Queue one STATUSTEXT on the normal TX path (thread mode: boot reports). */
void orvs_port_text(uint8_t severity, const char *text);

/* Called by the fault handlers with the exception stack frame. */
void orvs_fault_report(const uint32_t *frame, uint32_t exc_return);
void orvs_fault_report_unexpected(void);

/* Write "name=XXXXXXXX" (8 hex digits) at out; returns chars written. */
uint32_t orvs_fault_hex(char *out, const char *name, uint32_t v);

#endif
