#include "usart.h"
#include "board.h"
#include "regs.h"

void USART2_IRQHandler(void);
void DMA1_Stream6_IRQHandler(void);

#define U(off) ORVS_REG(USART2_BASE, off)
#define D(off) ORVS_REG(DMA1_BASE, off)
#define TX_TIMEOUT 2000000u   /* polled waits: far longer than one byte at any baud */

typedef struct {
    uint8_t tx[ORVS_USART_TX_RING];
    uint8_t rx[ORVS_USART_RX_RING];
    volatile uint32_t tx_head, tx_tail;  /* head: next write (main); tail: next to send */
    volatile uint32_t tx_inflight;       /* bytes the running DMA transfer covers */
    volatile uint32_t rx_head, rx_tail;  /* head: ISR; tail: main */
    uint8_t dma_ok;
    orvs_usart_stats_t st;
} orvs_usart_t;

static orvs_usart_t g_u;

static inline uint32_t irq_save(void)
{
    uint32_t primask;
    __asm volatile("mrs %0, primask\n cpsid i" : "=r"(primask)::"memory");
    return primask;
}

static inline void irq_restore(uint32_t primask)
{
    __asm volatile("msr primask, %0" ::"r"(primask) : "memory");
}

static void nvic_enable(uint32_t irq, uint32_t prio)
{
    volatile uint8_t *ipr = (volatile uint8_t *)(uintptr_t)(NVIC_BASE + NVIC_IPR0_OFF);
    ipr[irq] = (uint8_t)(prio << 4);   /* STM32F4: 4 priority bits, the high nibble */
    ORVS_REG(NVIC_BASE, NVIC_ISER0_OFF + 4u * (irq / 32u)) = 1u << (irq % 32u);
}

/* Start DMA on the contiguous run at tx_tail (caller holds interrupts off). */
static void dma_kick(void)
{
    if (g_u.tx_inflight || g_u.tx_head == g_u.tx_tail) return;
    uint32_t tail = g_u.tx_tail % ORVS_USART_TX_RING;
    uint32_t used = g_u.tx_head - g_u.tx_tail;
    uint32_t run = ORVS_USART_TX_RING - tail;
    if (run > used) run = used;
    D(DMA_HIFCR_OFF) = ORVS_MSK(DMA_HIFCR_CTCIF6) | ORVS_MSK(DMA_HIFCR_CHTIF6) |
                       ORVS_MSK(DMA_HIFCR_CTEIF6) | ORVS_MSK(DMA_HIFCR_CDMEIF6) |
                       ORVS_MSK(DMA_HIFCR_CFEIF6);
    D(DMA_S6M0AR_OFF) = (uint32_t)(uintptr_t)&g_u.tx[tail];
    D(DMA_S6NDTR_OFF) = run;
    g_u.tx_inflight = run;
    U(USART_SR_OFF) = ~ORVS_MSK(USART_SR_TC);       /* rc_w0 */
    D(DMA_S6CR_OFF) |= ORVS_MSK(DMA_S6CR_EN);
}

void DMA1_Stream6_IRQHandler(void)
{
    uint32_t isr = D(DMA_HISR_OFF);
    D(DMA_HIFCR_OFF) = ORVS_MSK(DMA_HIFCR_CTCIF6) | ORVS_MSK(DMA_HIFCR_CTEIF6) |
                       ORVS_MSK(DMA_HIFCR_CHTIF6) | ORVS_MSK(DMA_HIFCR_CFEIF6);
    if (isr & (ORVS_MSK(DMA_HISR_TCIF6) | ORVS_MSK(DMA_HISR_TEIF6))) {
        g_u.tx_tail += g_u.tx_inflight;   /* a transfer error drops the run, never wedges */
        g_u.tx_inflight = 0;
        dma_kick();
    }
}

static int dma_init(void)
{
    ORVS_REG(RCC_BASE, RCC_AHB1ENR_OFF) |= ORVS_MSK(RCC_AHB1ENR_DMA1EN);
    (void)ORVS_REG(RCC_BASE, RCC_AHB1ENR_OFF);
    D(DMA_S6CR_OFF) = 0u;
    D(DMA_S6PAR_OFF) = USART2_BASE + USART_DR_OFF;
    /* A working DMA reads its registers back; QEMU's stub reads 0. */
    if (D(DMA_S6PAR_OFF) != USART2_BASE + USART_DR_OFF) return 0;
    D(DMA_S6CR_OFF) = ORVS_VAL(DMA_S6CR_CHSEL, 4u) | ORVS_MSK(DMA_S6CR_MINC) |
                      ORVS_VAL(DMA_S6CR_DIR, 1u) /* memory to peripheral */ |
                      ORVS_MSK(DMA_S6CR_TCIE);
    U(USART_CR3_OFF) |= ORVS_MSK(USART_CR3_DMAT);
    nvic_enable(ORVS_IRQ_DMA1_Stream6, 6u);
    return 1;
}

void USART2_IRQHandler(void)
{
    uint32_t sr = U(USART_SR_OFF);
    if (sr & (ORVS_MSK(USART_SR_RXNE) | ORVS_MSK(USART_SR_ORE))) {
        uint8_t b = (uint8_t)U(USART_DR_OFF);      /* reading DR clears RXNE and ORE */
        if (sr & ORVS_MSK(USART_SR_ORE)) g_u.st.rx_overflows++;
        if (sr & (ORVS_MSK(USART_SR_FE) | ORVS_MSK(USART_SR_NF))) g_u.st.rx_errors++;
        if (g_u.rx_head - g_u.rx_tail < ORVS_USART_RX_RING) {
            g_u.rx[g_u.rx_head % ORVS_USART_RX_RING] = b;
            g_u.rx_head++;
        } else {
            g_u.st.rx_overflows++;
        }
    }
}

void orvs_usart_init(uint32_t pclk1_hz, uint32_t baud)
{
    ORVS_REG(RCC_BASE, RCC_APB1ENR_OFF) |= ORVS_MSK(RCC_APB1ENR_USART2EN);
    (void)ORVS_REG(RCC_BASE, RCC_APB1ENR_OFF);
    orvs_gpio_mode(GPIOA_BASE, ORVS_PIN_USART_TX, ORVS_GPIO_AF, 7u);
    orvs_gpio_mode(GPIOA_BASE, ORVS_PIN_USART_RX, ORVS_GPIO_AF, 7u);

    /* Oversampling by 16: USARTDIV = pclk / (16 baud), in 1/16ths, rounded. */
    uint32_t div16 = (pclk1_hz + baud / 2u) / baud;
    U(USART_CR1_OFF) = 0u;
    U(USART_BRR_OFF) = ORVS_VAL(USART_BRR_DIV_Mantissa, div16 >> 4) |
                       ORVS_VAL(USART_BRR_DIV_Fraction, div16 & 0xFu);
    U(USART_CR1_OFF) = ORVS_MSK(USART_CR1_UE) | ORVS_MSK(USART_CR1_TE) |
                       ORVS_MSK(USART_CR1_RE) | ORVS_MSK(USART_CR1_RXNEIE);
    g_u.dma_ok = (uint8_t)dma_init();
    g_u.st.dma = g_u.dma_ok;
    nvic_enable(ORVS_IRQ_USART2, 5u);
}

static int put_polled(uint8_t b)
{
    for (uint32_t i = 0; i < TX_TIMEOUT; i++) {
        if (U(USART_SR_OFF) & ORVS_MSK(USART_SR_TXE)) {
            U(USART_DR_OFF) = b;
            return 0;
        }
    }
    return -1;
}

int orvs_usart_write(const uint8_t *buf, uint32_t len)
{
    if (!g_u.dma_ok) {
        for (uint32_t i = 0; i < len; i++) {
            if (put_polled(buf[i]) != 0) {
                g_u.st.tx_dropped_packets++;
                return -1;
            }
        }
        return 0;
    }
    uint32_t used = g_u.tx_head - g_u.tx_tail;
    if (len > ORVS_USART_TX_RING - used) {
        g_u.st.tx_dropped_packets++;
        return -1;
    }
    uint32_t head = g_u.tx_head;
    for (uint32_t i = 0; i < len; i++) g_u.tx[(head + i) % ORVS_USART_TX_RING] = buf[i];
    uint32_t pm = irq_save();
    g_u.tx_head = head + len;
    dma_kick();
    irq_restore(pm);
    return 0;
}

uint32_t orvs_usart_read(uint8_t *buf, uint32_t cap)
{
    uint32_t n = 0;
    while (n < cap && g_u.rx_tail != g_u.rx_head) {
        buf[n++] = g_u.rx[g_u.rx_tail % ORVS_USART_RX_RING];
        g_u.rx_tail++;
    }
    return n;
}

void orvs_usart_flush(void)
{
    for (uint32_t i = 0; i < TX_TIMEOUT && g_u.tx_head != g_u.tx_tail; i++) {
    }
    for (uint32_t i = 0; i < TX_TIMEOUT; i++) {
        if (U(USART_SR_OFF) & ORVS_MSK(USART_SR_TC)) break;
    }
}

void orvs_usart_panic_write(const uint8_t *buf, uint32_t len)
{
    (void)irq_save();
    if (g_u.dma_ok) {
        D(DMA_S6CR_OFF) &= ~ORVS_MSK(DMA_S6CR_EN);
        for (uint32_t i = 0; i < TX_TIMEOUT && (D(DMA_S6CR_OFF) & ORVS_MSK(DMA_S6CR_EN)); i++) {
        }
    }
    for (uint32_t i = 0; i < len; i++) (void)put_polled(buf[i]);
    for (uint32_t i = 0; i < TX_TIMEOUT; i++) {
        if (U(USART_SR_OFF) & ORVS_MSK(USART_SR_TC)) break;
    }
}

void orvs_usart_stats(orvs_usart_stats_t *out)
{
    *out = g_u.st;
}
