#include "flash_table.h"
#include "regs.h"
#include "orvs/caltable.h"

extern const uint8_t _stable[];

#define F(off) ORVS_REG(FLASH_BASE, off)
#define FLASH_ERR_MASK (ORVS_MSK(FLASH_SR_OPERR) | ORVS_MSK(FLASH_SR_WRPERR) | \
                        ORVS_MSK(FLASH_SR_PGAERR) | ORVS_MSK(FLASH_SR_PGPERR) | \
                        ORVS_MSK(FLASH_SR_PGSERR))
/* RM0090 / datasheet: 128 KB sector erase max 4 s (x8), word program max 100 us.
 * Loop polls from RAM take ~10 cycles: 2^30 polls is > 60 s at 168 MHz. */
#define ERASE_POLLS (1u << 30)
#define PROG_POLLS 200000u
#define IWDG_KICK 0xAAAAu

const uint8_t *orvs_flash_table_stored(uint32_t *len)
{
    const uint8_t *p = _stable;
    uint32_t first = (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
                     ((uint32_t)p[3] << 24);
    if (first == 0xFFFFFFFFu) {
        *len = 0;
        return 0;
    }
    if (p[0] == 'O' && p[1] == 'R' && p[2] == 'V' && p[3] == 'C') {
        uint32_t nx = (uint32_t)p[8] | ((uint32_t)p[9] << 8);
        uint32_t ny = (uint32_t)p[10] | ((uint32_t)p[11] << 8);
        uint32_t n = ORVS_CAL_HEADER_SIZE + 8u * nx * ny + 4u;
        *len = n <= ORVS_TABLE_SECTOR_SIZE ? n : ORVS_TABLE_SECTOR_SIZE;
        return p;
    }
    *len = ORVS_CAL_HEADER_SIZE + 4u;
    return p;
}

/* Runs from RAM (.data, copied at reset): no flash fetch while the flash is busy.
 * Only inline register accesses inside. Words are assembled from bytes (no
 * aliasing of the caller's byte buffer), the tail padded with erased 0xFF. */
__attribute__((section(".ramfunc"), noinline, long_call))
static int ram_erase_program(const uint8_t *buf, uint32_t len, volatile uint32_t *dst)
{
    F(FLASH_SR_OFF) = FLASH_ERR_MASK | ORVS_MSK(FLASH_SR_EOP);   /* clear by writing 1 */
    F(FLASH_CR_OFF) = ORVS_VAL(FLASH_CR_PSIZE, 2u) | ORVS_MSK(FLASH_CR_SER) |
                      ORVS_VAL(FLASH_CR_SNB, ORVS_TABLE_SECTOR);
    F(FLASH_CR_OFF) |= ORVS_MSK(FLASH_CR_STRT);
    uint32_t i = 0;
    for (; i < ERASE_POLLS && (F(FLASH_SR_OFF) & ORVS_MSK(FLASH_SR_BSY)); i++) {
        if ((i & 0xFFFFu) == 0u) ORVS_REG(IWDG_BASE, IWDG_KR_OFF) = IWDG_KICK;
    }
    if (i == ERASE_POLLS) return ORVS_FT_E_BUSY;
    if (F(FLASH_SR_OFF) & FLASH_ERR_MASK) return ORVS_FT_E_PROGRAM;
    F(FLASH_CR_OFF) = ORVS_VAL(FLASH_CR_PSIZE, 2u) | ORVS_MSK(FLASH_CR_PG);
    uint32_t nwords = (len + 3u) / 4u;
    for (uint32_t w = 0; w < nwords; w++) {
        uint32_t word = 0xFFFFFFFFu;
        for (uint32_t b = 0; b < 4u && 4u * w + b < len; b++) {
            word &= ~(0xFFu << (8u * b));
            word |= (uint32_t)buf[4u * w + b] << (8u * b);
        }
        dst[w] = word;
        uint32_t j = 0;
        for (; j < PROG_POLLS && (F(FLASH_SR_OFF) & ORVS_MSK(FLASH_SR_BSY)); j++) {
        }
        if (j == PROG_POLLS) return ORVS_FT_E_BUSY;
        if (F(FLASH_SR_OFF) & FLASH_ERR_MASK) return ORVS_FT_E_PROGRAM;
        if ((w & 0xFFu) == 0u) ORVS_REG(IWDG_BASE, IWDG_KR_OFF) = IWDG_KICK;
    }
    F(FLASH_CR_OFF) = 0u;
    return ORVS_FT_OK;
}

int orvs_flash_table_write(const uint8_t *buf, uint32_t len)
{
    if (len > ORVS_TABLE_SECTOR_SIZE) return ORVS_FT_E_SIZE;
    F(FLASH_KEYR_OFF) = 0x45670123u;   /* RM0090 3.5.1 unlock keys */
    F(FLASH_KEYR_OFF) = 0xCDEF89ABu;
    if (F(FLASH_CR_OFF) & ORVS_MSK(FLASH_CR_LOCK)) return ORVS_FT_E_LOCKED;

    uint32_t primask;
    __asm volatile("mrs %0, primask\n cpsid i" : "=r"(primask)::"memory");
    volatile uint32_t *dst = (volatile uint32_t *)(uintptr_t)ORVS_TABLE_SECTOR_ADDR;
    int rc = ram_erase_program(buf, len, dst);
    F(FLASH_CR_OFF) = ORVS_MSK(FLASH_CR_LOCK);
    __asm volatile("msr primask, %0" ::"r"(primask) : "memory");
    if (rc != ORVS_FT_OK) return rc;

    const volatile uint8_t *rd = (const volatile uint8_t *)(uintptr_t)ORVS_TABLE_SECTOR_ADDR;
    for (uint32_t i = 0; i < len; i++) {
        if (rd[i] != buf[i]) return ORVS_FT_E_VERIFY;
    }
    return ORVS_FT_OK;
}

int orvs_flash_table_store(void *ctx, const uint8_t *buf, uint32_t len)
{
    (void)ctx;
    return orvs_flash_table_write(buf, len) == ORVS_FT_OK ? 0 : -1;
}
