#include "semihost.h"

#define SYS_EXIT_EXTENDED 0x20u
#define SYS_GET_CMDLINE 0x15u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u

static uint32_t call(uint32_t op, volatile void *arg)
{
    register uint32_t r0 __asm("r0") = op;
    register volatile void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

int orvs_semihost_cmdline(char *buf, uint32_t cap)
{
    volatile uint32_t block[2] = {(uint32_t)(uintptr_t)buf, cap};
    if (cap == 0u) return -1;
    buf[0] = '\0';
    if (call(SYS_GET_CMDLINE, block) != 0u) return -1;
    buf[cap - 1u] = '\0';
    return 0;
}

uint32_t orvs_semihost_arg(const char *cmdline, const char *key, uint32_t dflt)
{
    for (const char *p = cmdline; *p; p++) {
        if (p != cmdline && p[-1] != ' ') continue;
        uint32_t k = 0;
        while (key[k] && p[k] == key[k]) k++;
        if (key[k] || p[k] != '=') continue;
        uint32_t v = 0, digits = 0;
        for (const char *q = p + k + 1; *q >= '0' && *q <= '9' && digits < 9; q++, digits++)
            v = v * 10u + (uint32_t)(*q - '0');
        return digits ? v : dflt;
    }
    return dflt;
}

void orvs_semihost_exit(uint32_t code)
{
    volatile uint32_t block[2] = {ADP_STOPPED_APPLICATION_EXIT, code};
    (void)call(SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}
