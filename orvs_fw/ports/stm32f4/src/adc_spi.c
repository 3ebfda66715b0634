#include "acq.h"
#include "adc.h"
#include "board.h"
#include "regs.h"
#include "timebase.h"

void TIM2_IRQHandler(void);
void DMA2_Stream2_IRQHandler(void);

#define S(off) ORVS_REG(SPI1_BASE, off)
#define T(off) ORVS_REG(TIM2_BASE, off)
#define D2(off) ORVS_REG(DMA2_BASE, off)
#define SPI_TIMEOUT 1000u      /* polls of RXNE; one byte takes ~130 core cycles at 10.5 MHz */
#define SEG_TIMEOUT_US 50000u  /* a timer-paced segment that has not finished by then has stalled */

typedef struct {
    uint32_t cyc_per_us;
    uint32_t t0_cycles;        /* frame start */
    uint32_t seq;
    uint8_t tim_ok;
    /* the running timer-paced segment (ISR side) */
    const orvs_segment_t *seg;
    orvs_frame_t *f;
    uint32_t k;                /* conversions done in this segment (ISR side only: one */
    uint16_t flags;            /*  priority level, the main loop touches them with IRQs off) */
    uint8_t dma_ok;            /* SPI1 DMA (DMA2 streams 2/3) answers: conversions by DMA */
    uint8_t in_flight;         /* a DMA conversion is running */
    uint32_t issued;           /* conversions started in this segment (DMA path) */
    uint32_t next_t_ns;        /* DMA path: the next conversion's time (from the frame's t0) */
    uint32_t period_ns;        /* DMA path: the timer's period, an exact number of ns */
    uint32_t n_conv;           /* DMA path: the running segment's, copied for the ISRs */
    uint8_t rr, nch;           /* DMA path: round-robin position, channels */
    uint8_t ch[ORVS_SEG_MAX_CH];
    uint8_t pending_ch;        /* the running conversion's channel */
    uint8_t complete;          /* polled path: a segment finished, not yet taken */
    uint32_t complete_cycles;  /* ... at this cycle count */
    uint64_t deadline_us;      /* timer path: the running segment has stalled after this */
    orvs_adc_stats_t st;
} orvs_adc_t;

static orvs_adc_t g_a;

static int spi_byte(uint8_t out, uint8_t *in)
{
    S(SPI_DR_OFF) = out;
    for (uint32_t i = 0; i < SPI_TIMEOUT; i++) {
        if (S(SPI_SR_OFF) & ORVS_MSK(SPI_SR_RXNE)) {
            *in = (uint8_t)S(SPI_DR_OFF);
            return 0;
        }
    }
    return -1;
}

/* One conversion; returns 0 and *value, or -1 on an SPI stall. */
static int convert(uint8_t ch, uint16_t *value)
{
    uint8_t dummy, msb, lsb;
    orvs_gpio_set(GPIOA_BASE, ORVS_PIN_CS, 0);
    int err = spi_byte(ORVS_ADC_CMD(ch), &dummy) | spi_byte(0u, &msb) | spi_byte(0u, &lsb);
    orvs_gpio_set(GPIOA_BASE, ORVS_PIN_CS, 1);
    *value = (uint16_t)(((uint16_t)msb << 8) | lsb);
    return err;
}

static uint32_t ns_since_t0(uint32_t now_cycles)
{
    uint32_t dc = now_cycles - g_a.t0_cycles;
    if (dc < 4000000u) return dc * 1000u / g_a.cyc_per_us;   /* 32-bit while < ~24 ms */
    return (uint32_t)((uint64_t)dc * 1000u / g_a.cyc_per_us);
}

/* Convert channel k of seg at "now" and append it. */
static void sample(const orvs_segment_t *seg, orvs_frame_t *f, uint32_t k, uint16_t *flags)
{
    uint8_t ch = seg->ch[k % seg->nch];
    uint32_t t_ns = ns_since_t0(orvs_cycles());
    uint16_t v = 0;
    if (convert(ch, &v) != 0) {
        g_a.st.spi_timeouts++;
        *flags |= ORVS_FRAME_OVERRUN;
    }
    g_a.st.conversions++;
    if (f->n >= ORVS_MAX_SAMPLES) {
        *flags |= ORVS_FRAME_OVERRUN;
        return;
    }
    orvs_sample_t *s = &f->s[f->n++];
    s->t_ns = t_ns;
    s->value = v;
    s->channel = ch;
    s->_pad = 0;
}

/* The conversion's 3 bytes: command, then two dummies that clock out MSB, LSB. */
static uint8_t g_tx[3];
static uint8_t g_rx[3];

static void segment_finished(void)
{
    T(TIM_CR1_OFF) &= ~ORVS_MSK(TIM_CR1_CEN);
    g_a.seg = 0;
    g_a.f->flags |= g_a.flags;
    orvs_acq_segment_done();   /* next segment (re-arms TIM2) or frame complete */
}

/* DMA path, per conversion (TIM2 update): stamp, CS low, start the 3-byte
 * transfer on SPI1's RX and TX streams; the RX stream's transfer-complete
 * interrupt ends it. No CPU while the 24 SPI clocks run. */
#define DMA_LIFCR_ALL                                                                      \
    (ORVS_MSK(DMA_LIFCR_CTCIF2) | ORVS_MSK(DMA_LIFCR_CHTIF2) | ORVS_MSK(DMA_LIFCR_CTEIF2) |      \
     ORVS_MSK(DMA_LIFCR_CDMEIF2) | ORVS_MSK(DMA_LIFCR_CFEIF2) | ORVS_MSK(DMA_LIFCR_CTCIF3) |     \
     ORVS_MSK(DMA_LIFCR_CHTIF3) | ORVS_MSK(DMA_LIFCR_CTEIF3) | ORVS_MSK(DMA_LIFCR_CDMEIF3) |    \
     ORVS_MSK(DMA_LIFCR_CFEIF3))
static uint32_t g_s2cr, g_s3cr;   /* the streams' configuration (EN clear) */
#define CS_LOW (1u << (ORVS_POS(GPIO_BSRR_BR0) + ORVS_PIN_CS))
#define CS_HIGH (1u << (ORVS_POS(GPIO_BSRR_BS0) + ORVS_PIN_CS))

static void dma_conversion(void)
{
    if (g_a.in_flight) {           /* the last one has not finished: a late conversion */
        g_a.flags |= ORVS_FRAME_OVERRUN;
        g_a.st.late++;
        return;
    }
    uint32_t i = g_a.issued;
    if (i >= g_a.n_conv) return;
    g_a.issued = i + 1u;
    uint8_t ch = g_a.ch[g_a.rr];
    g_a.rr = (uint8_t)(g_a.rr + 1u == g_a.nch ? 0u : g_a.rr + 1u);
    g_a.pending_ch = ch;
    g_tx[0] = ORVS_ADC_CMD(ch);
    ORVS_REG(GPIOA_BASE, GPIO_BSRR_OFF) = CS_LOW;
    D2(DMA_LIFCR_OFF) = DMA_LIFCR_ALL;
    D2(DMA_S2NDTR_OFF) = 3u;
    D2(DMA_S3NDTR_OFF) = 3u;
    g_a.in_flight = 1u;
    D2(DMA_S2CR_OFF) = g_s2cr | ORVS_MSK(DMA_S2CR_EN);   /* RX first, so no byte is missed */
    D2(DMA_S3CR_OFF) = g_s3cr | ORVS_MSK(DMA_S3CR_EN);
}

void DMA2_Stream2_IRQHandler(void)
{
    uint32_t isr = D2(DMA_LISR_OFF);
    D2(DMA_LIFCR_OFF) = DMA_LIFCR_ALL;
    ORVS_REG(GPIOA_BASE, GPIO_BSRR_OFF) = CS_HIGH;
    g_a.in_flight = 0u;
    if (g_a.seg == 0) return;
    if (isr & ORVS_MSK(DMA_LISR_TEIF2)) {
        g_a.st.spi_timeouts++;
        g_a.flags |= ORVS_FRAME_OVERRUN;
    }
    g_a.st.conversions++;
    orvs_frame_t *f = g_a.f;
    uint16_t n = f->n;
    /* conversion k starts at update k + 1 of the timer: its time is exact (the CS
     * edge lags it by the interrupt's entry, a constant ~0.2 us) */
    uint32_t t = g_a.next_t_ns;
    g_a.next_t_ns = t + g_a.period_ns;
    if (n < ORVS_MAX_SAMPLES) {
        orvs_sample_t *x = &f->s[n];
        f->n = (uint16_t)(n + 1u);
        x->t_ns = t;
        x->value = (uint16_t)(((uint16_t)g_rx[1] << 8) | g_rx[2]);
        x->channel = g_a.pending_ch;
        x->_pad = 0;
    } else {
        g_a.flags |= ORVS_FRAME_OVERRUN;
    }
    if (++g_a.k >= g_a.n_conv) segment_finished();
}

void TIM2_IRQHandler(void)
{
    T(TIM_SR_OFF) = ~ORVS_MSK(TIM_SR_UIF);   /* rc_w0 */
    const orvs_segment_t *seg = g_a.seg;
    if (seg == 0) return;
    if (g_a.dma_ok) {
        dma_conversion();
        return;
    }
    uint16_t fl = g_a.flags;
    sample(seg, g_a.f, g_a.k, &fl);
    g_a.flags = fl;
    if (++g_a.k >= seg->n_conv) segment_finished();
}

/* SPI1 RX/TX on DMA2 streams 2/3 (channel 3), byte-wide, memory incremented, the
 * RX stream's transfer-complete interrupt at the TIM2 priority (they never nest).
 * 0 where the DMA does not read back its registers (not clocked; QEMU's stub). */
static int spi_dma_init(void)
{
    ORVS_REG(RCC_BASE, RCC_AHB1ENR_OFF) |= ORVS_MSK(RCC_AHB1ENR_DMA2EN);
    (void)ORVS_REG(RCC_BASE, RCC_AHB1ENR_OFF);
    D2(DMA_S2CR_OFF) = 0u;
    D2(DMA_S3CR_OFF) = 0u;
    D2(DMA_S2PAR_OFF) = SPI1_BASE + SPI_DR_OFF;
    if (D2(DMA_S2PAR_OFF) != SPI1_BASE + SPI_DR_OFF) return 0;
    D2(DMA_S3PAR_OFF) = SPI1_BASE + SPI_DR_OFF;
    D2(DMA_S2M0AR_OFF) = (uint32_t)(uintptr_t)g_rx;
    D2(DMA_S3M0AR_OFF) = (uint32_t)(uintptr_t)g_tx;
    g_s2cr = ORVS_VAL(DMA_S2CR_CHSEL, 3u) | ORVS_MSK(DMA_S2CR_MINC) |
             ORVS_VAL(DMA_S2CR_DIR, 0u) /* peripheral to memory */ |
             ORVS_MSK(DMA_S2CR_TCIE) | ORVS_MSK(DMA_S2CR_TEIE);
    g_s3cr = ORVS_VAL(DMA_S3CR_CHSEL, 3u) | ORVS_MSK(DMA_S3CR_MINC) |
             ORVS_VAL(DMA_S3CR_DIR, 1u) /* memory to peripheral */;
    D2(DMA_S2CR_OFF) = g_s2cr;
    D2(DMA_S3CR_OFF) = g_s3cr;
    S(SPI_CR2_OFF) |= ORVS_MSK(SPI_CR2_RXDMAEN) | ORVS_MSK(SPI_CR2_TXDMAEN);
    volatile uint8_t *ipr = (volatile uint8_t *)(uintptr_t)(NVIC_BASE + NVIC_IPR0_OFF);
    ipr[ORVS_IRQ_DMA2_Stream2] = (uint8_t)(2u << 4);
    ORVS_REG(NVIC_BASE, NVIC_ISER0_OFF + 4u * (ORVS_IRQ_DMA2_Stream2 / 32u)) =
        1u << (ORVS_IRQ_DMA2_Stream2 % 32u);
    return 1;
}

static int tim2_init(uint32_t tim_hz)
{
    ORVS_REG(RCC_BASE, RCC_APB1ENR_OFF) |= ORVS_MSK(RCC_APB1ENR_TIM2EN);
    (void)ORVS_REG(RCC_BASE, RCC_APB1ENR_OFF);
    T(TIM_CR1_OFF) = 0u;
    T(TIM_PSC_OFF) = 0u;
    T(TIM_ARR_OFF) = 0xFFFFFFFFu;
    T(TIM_CR1_OFF) = ORVS_MSK(TIM_CR1_CEN);
    uint32_t c0 = T(TIM_CNT_OFF);
    for (volatile int i = 0; i < 64; i++) {
    }
    int moving = T(TIM_CNT_OFF) != c0;
    T(TIM_CR1_OFF) = 0u;
    (void)tim_hz;
    if (!moving) return 0;   /* not clocked (or not modelled, as in QEMU): use the polled path */
    T(TIM_DIER_OFF) = ORVS_MSK(TIM_DIER_UIE);
    volatile uint8_t *ipr = (volatile uint8_t *)(uintptr_t)(NVIC_BASE + NVIC_IPR0_OFF);
    ipr[ORVS_IRQ_TIM2] = (uint8_t)(2u << 4);   /* above USART/DMA: sample timing first */
    ORVS_REG(NVIC_BASE, NVIC_ISER0_OFF + 4u * (ORVS_IRQ_TIM2 / 32u)) = 1u << (ORVS_IRQ_TIM2 % 32u);
    return 1;
}

static uint32_t g_tim_hz;

void orvs_adc_init(const orvs_clock_t *clk)
{
    g_a.cyc_per_us = orvs_cycles_per_us();
    ORVS_REG(RCC_BASE, RCC_APB2ENR_OFF) |= ORVS_MSK(RCC_APB2ENR_SPI1EN);
    (void)ORVS_REG(RCC_BASE, RCC_APB2ENR_OFF);
    orvs_gpio_set(GPIOA_BASE, ORVS_PIN_CS, 1);
    orvs_gpio_mode(GPIOA_BASE, ORVS_PIN_CS, ORVS_GPIO_OUT, 0);
    orvs_gpio_mode(GPIOA_BASE, ORVS_PIN_SCK, ORVS_GPIO_AF, 5u);
    orvs_gpio_mode(GPIOA_BASE, ORVS_PIN_MISO, ORVS_GPIO_AF, 5u);
    orvs_gpio_mode(GPIOA_BASE, ORVS_PIN_MOSI, ORVS_GPIO_AF, 5u);
    /* Master, mode 0, 8-bit, MSB first, software NSS, f_PCLK2 / 8 (10.5 MHz at 84 MHz):
     * 24 clocks = 2.3 us per conversion, inside the 10.6 us period of 94 ksps. */
    uint32_t br = clk->pclk2_hz > 42000000u ? 2u : 0u;   /* /8, or /2 on the 16 MHz fallback */
    S(SPI_CR1_OFF) = ORVS_MSK(SPI_CR1_MSTR) | ORVS_VAL(SPI_CR1_BR, br) |
                     ORVS_MSK(SPI_CR1_SSM) | ORVS_MSK(SPI_CR1_SSI);
    S(SPI_CR1_OFF) |= ORVS_MSK(SPI_CR1_SPE);
    g_tim_hz = clk->tim2_hz;
    g_a.tim_ok = (uint8_t)tim2_init(clk->tim2_hz);
    g_a.dma_ok = (uint8_t)(g_a.tim_ok && spi_dma_init());
    g_a.st.timer_paced = g_a.tim_ok;
    g_a.st.replay = 0;
}

int orvs_adc_frame_begin(orvs_frame_t *f)
{
    f->t0_us = orvs_time_us();
    g_a.t0_cycles = orvs_cycles();
    f->seq = g_a.seq++;
    f->n = 0;
    f->flags = 0;
    return 1;
}

static void acquire_polled(const orvs_segment_t *seg, orvs_frame_t *f)
{
    uint32_t period = (uint32_t)((uint64_t)seg->period_ns * g_a.cyc_per_us / 1000u);
    uint32_t start = orvs_cycles();
    uint16_t fl = 0;
    for (uint32_t k = 0; k < seg->n_conv; k++) {
        uint32_t due = start + k * period;
        while ((int32_t)(orvs_cycles() - due) < 0) {
        }
        if ((uint32_t)(orvs_cycles() - due) > period) {
            g_a.st.late++;
            fl |= ORVS_FRAME_OVERRUN;
        }
        sample(seg, f, k, &fl);
    }
    f->flags |= fl;
}

static uint32_t gcd_u32(uint32_t a, uint32_t b)
{
    while (b) {
        uint32_t t = a % b;
        a = b;
        b = t;
    }
    return a;
}

/* Arm TIM2 for seg and return: the update interrupt converts (and chains). On
 * the DMA path the period is rounded up to a whole number of ns (at 84 MHz a
 * multiple of 21 ticks, 250 ns: 10750 ns for the 10638 ns asked), so the
 * samples' times are exactly uniform and the core's closed-form fit applies. */
/* The DMA path's timer ticks for a period: rounded up to whole ns steps. */
static uint32_t dma_ticks(uint32_t period_ns)
{
    uint32_t g = g_tim_hz / gcd_u32(g_tim_hz, 1000000000u);   /* ticks per whole ns step */
    uint32_t ticks = (uint32_t)(((uint64_t)period_ns * g_tim_hz + 999999999u) / 1000000000u);
    return (ticks + g - 1u) / g * g;
}

uint32_t orvs_adc_period_ns(uint32_t period_ns)
{
    if (!g_a.dma_ok || g_tim_hz == 0u) return period_ns;
    return (uint32_t)((uint64_t)dma_ticks(period_ns) * 1000000000u / g_tim_hz);
}

static void start_timer(const orvs_segment_t *seg, orvs_frame_t *f)
{
    uint32_t arr = (uint32_t)((uint64_t)seg->period_ns * g_tim_hz / 1000000000u);
    if (g_a.dma_ok) {
        uint32_t ticks = dma_ticks(seg->period_ns);
        arr = ticks;
        g_a.period_ns = (uint32_t)((uint64_t)ticks * 1000000000u / g_tim_hz);
        g_a.next_t_ns = ns_since_t0(orvs_cycles()) + g_a.period_ns;
        g_a.n_conv = seg->n_conv;
        g_a.nch = seg->nch;
        g_a.rr = 0u;
        for (uint32_t c = 0; c < ORVS_SEG_MAX_CH; c++) g_a.ch[c] = seg->ch[c];
    }
    g_a.f = f;
    g_a.k = 0;
    g_a.issued = 0;
    g_a.flags = 0;
    g_a.deadline_us = orvs_time_us() + SEG_TIMEOUT_US;
    T(TIM_ARR_OFF) = arr ? arr - 1u : 0u;
    T(TIM_CNT_OFF) = 0u;
    T(TIM_EGR_OFF) = ORVS_MSK(TIM_EGR_UG);          /* load ARR now */
    T(TIM_SR_OFF) = ~ORVS_MSK(TIM_SR_UIF);
    g_a.seg = seg;
    T(TIM_CR1_OFF) = ORVS_MSK(TIM_CR1_CEN);
}

void orvs_adc_start(const orvs_segment_t *seg, orvs_frame_t *f)
{
    if (seg->nch == 0 || seg->nch > ORVS_SEG_MAX_CH) {
        f->flags |= ORVS_FRAME_OVERRUN;
        g_a.complete = 1u;
        g_a.complete_cycles = orvs_cycles();
        return;
    }
    if (g_a.tim_ok) {
        start_timer(seg, f);
        return;
    }
    acquire_polled(seg, f);
    g_a.complete = 1u;
    g_a.complete_cycles = orvs_cycles();
}

int orvs_adc_take_complete(uint32_t *at_cycles)
{
    if (!g_a.complete) return 0;
    g_a.complete = 0u;
    *at_cycles = g_a.complete_cycles;
    return 1;
}

int orvs_adc_busy(void)
{
    return g_a.seg != 0;
}

void orvs_adc_abort(orvs_frame_t *f)
{
    if (g_a.seg == 0 || orvs_time_us() <= g_a.deadline_us) return;
    __asm volatile("cpsid i" ::: "memory");
    int running = g_a.seg != 0;
    T(TIM_CR1_OFF) = 0u;                              /* stalled timer: never hang the loop */
    if (g_a.dma_ok) {
        D2(DMA_S2CR_OFF) = g_s2cr;
        D2(DMA_S3CR_OFF) = g_s3cr;
        orvs_gpio_set(GPIOA_BASE, ORVS_PIN_CS, 1);
        g_a.in_flight = 0u;
    }
    g_a.seg = 0;
    __asm volatile("cpsie i" ::: "memory");
    if (!running) return;
    f->flags |= ORVS_FRAME_OVERRUN;
    g_a.st.late++;
    orvs_acq_segment_done();
}

void orvs_adc_frame_end(orvs_frame_t *f)
{
    (void)f;
}

void orvs_adc_stats(orvs_adc_stats_t *out)
{
    *out = g_a.st;
}
