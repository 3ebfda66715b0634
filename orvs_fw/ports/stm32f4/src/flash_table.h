/* The calibration table's flash sector (sector 11, 128 KB at 0x080E0000, the
 * linker script keeps code out of it). Programming: unlock, erase the sector,
 * program 32-bit words, lock, then verify by reading back; every wait bounded,
 * run from RAM with interrupts off (flash reads stall during an erase) while
 * kicking the watchdog. QEMU's flash interface is a stub: the verify fails and
 * the upload is refused (ORVS_TABLE_RESULT_ERR_STORE), as it should be. */
#ifndef ORVS_STM32_FLASH_TABLE_H
#define ORVS_STM32_FLASH_TABLE_H

#include <stdint.h>

enum {
    ORVS_FT_OK = 0,
    ORVS_FT_E_SIZE = -1,     /* longer than the sector */
    ORVS_FT_E_BUSY = -2,     /* BSY never cleared (timeout) */
    ORVS_FT_E_PROGRAM = -3,  /* an error flag (WRP, PGA, PGP, PGS, OPERR) was raised */
    ORVS_FT_E_VERIFY = -4,   /* read back differs */
    ORVS_FT_E_LOCKED = -5    /* the unlock sequence did not take */
};

/* The stored table, for orvs_app_init: *len = 0 and NULL when the sector is erased;
 * otherwise the size its header implies (bounded by the sector), or a header's
 * worth when the header is not a table's (so the app reports it refused). */
const uint8_t *orvs_flash_table_stored(uint32_t *len);

/* Erase the sector and write buf[0..len); 0 or ORVS_FT_E_*. */
int orvs_flash_table_write(const uint8_t *buf, uint32_t len);

/* The app's table_store callback (ctx unused). */
int orvs_flash_table_store(void *ctx, const uint8_t *buf, uint32_t len);

#endif
