/* ORVS on the STM32F4DISCOVERY: bring-up, then the measurement loop.
 *
 * Boot: clock (HSE 168 MHz, or a fallback with ORVS_ST_CLOCK_FALLBACK), LEDs and
 * button, SysTick, USART2, watchdog, stored calibration table -> orvs_app_init.
 * Loop, pipelined over two frame buffers: frame n+1 is acquired (timer-paced,
 * acq.c) while frame n is processed: when frame n is complete, the next frame's
 * stages are decided from it (orvs_plan_after_frame), frame n+1 starts, and only
 * then frame n goes to the app (measurement, MAVLink), received bytes are served,
 * the app ticks, LEDs, watchdog. The measurement rate is the acquisition rate.
 * Processing that outlasts the next frame's acquisition is an overrun: counted
 * (ORVS_STATUS.overruns), red LED; the frame after it starts late (its sample
 * times are true, so it stays valid). */
#include <stdint.h>
#include "acq.h"
#include "adc.h"
#include "board.h"
#include "clock.h"
#include "fault.h"
#include "flash_table.h"
#include "iwdg.h"
#include "loop_budget.h"
#include "timebase.h"
#include "usart.h"
#include "orvs_app/app.h"
#ifdef ORVS_QEMU
#include "replay.h"
#include "semihost.h"
#endif

typedef struct {
    orvs_app_t app;          /* large (table buffers): static storage */
    orvs_frame_t frame[2];   /* double buffer: one acquiring, one processing */
    orvs_app_io_t io;
    orvs_clock_t clk;
    orvs_loop_budget_t lb;
    uint32_t tx_dropped_seen;
    uint32_t meas_seen;
    uint8_t button_prev;
} orvs_port_t;

static orvs_port_t g_port;

static void port_write(void *ctx, const uint8_t *buf, uint16_t len)
{
    orvs_port_t *p = ctx;
    if (orvs_usart_write(buf, len) != 0) {
        /* The link could not keep up: a budget overrun of the output, reported. */
        orvs_app_count_overrun(&p->app);
    }
}

static void serve_rx(orvs_port_t *p);

/* Wait (WFI) until the frame being acquired is complete; the link is served
 * meanwhile. */
static void wait_frame(orvs_port_t *p, orvs_frame_t *f)
{
    while (!orvs_acq_poll()) {
        orvs_adc_abort(f);           /* a stalled timer ends the frame (OVERRUN) */
        if (orvs_adc_busy()) __asm volatile("wfi");
        serve_rx(p);
    }
}

static void serve_rx(orvs_port_t *p)
{
    uint8_t buf[128];
    uint32_t n;
    while ((n = orvs_usart_read(buf, sizeof buf)) > 0) orvs_app_on_rx(&p->app, buf, (uint16_t)n);
}

static void leds(orvs_port_t *p, int overran)
{
    orvs_led_toggle(ORVS_LED_BLUE);
    int measuring = p->app.n.measurements != p->meas_seen;
    p->meas_seen = p->app.n.measurements;
    orvs_led(ORVS_LED_GREEN, measuring);
    orvs_led(ORVS_LED_ORANGE, p->app.table_state != ORVS_TABLE_OK);
    orvs_led(ORVS_LED_RED, overran || p->app.sticky_status != 0u);
}

/* The beacon table's frequency defaults locked to the board's real conversion
 * period (timer-rounded: 10750 ns, fs_ch 23255.81 Hz), not the 10638 ns the plan
 * asks for: a beacon is built to this sensor's rate (orvs_fw/README.md). Not
 * inlined: its locals stay off main's frame, the root of the deepest stack chain. */
__attribute__((noinline)) static void beacon_defaults(orvs_port_t *p)
{
    orvs_plan_state_t ps = p->app.core.plan;
    orvs_segment_t seg;
    orvs_plan_begin(&p->app.cfg, &ps, &seg);
    orvs_app_beacon_defaults(&p->app, orvs_adc_period_ns(seg.period_ns));
}

static void report_boot(orvs_port_t *p, int watchdog_reset)
{
    if (watchdog_reset) orvs_app_send_text(&p->app, MAV_SEVERITY_ERROR, "RESET BY WATCHDOG");
    if (p->clk.status) {
        char line[48] = "CLOCK FALLBACK ";
        const char *what = p->clk.source == ORVS_CLK_HSI_PLL ? "HSI PLL 168MHz" : "HSI 16MHz";
        uint32_t n = 15;
        for (uint32_t i = 0; what[i] && n < sizeof line - 1u; i++) line[n++] = what[i];
        line[n] = '\0';
        orvs_app_send_text(&p->app, MAV_SEVERITY_WARNING, line);
    }
    if (p->app.table_state == ORVS_TABLE_REFUSED)
        orvs_app_send_text(&p->app, MAV_SEVERITY_WARNING, "STORED TABLE REFUSED: UNCALIBRATED");
}

int main(void)
{
    orvs_port_t *p = &g_port;
    orvs_clock_init(&p->clk);
    orvs_board_init();
    orvs_led(ORVS_LED_RED, 1);                 /* on until the loop runs */
#ifdef ORVS_QEMU
    /* QEMU's SysTick counts at 168 MHz whatever the RCC says (its RCC is a stub,
     * so the clock falls back to HSI here): time it at the rate it really runs. */
    orvs_timebase_init(168000000u);
#else
    orvs_timebase_init(p->clk.sysclk_hz);
#endif
    __asm volatile("cpsie i" ::: "memory");
    orvs_usart_init(p->clk.pclk1_hz, ORVS_USART_BAUD);
    int wdg_reset = orvs_iwdg_start();

    p->io.write = port_write;
    p->io.table_store = orvs_flash_table_store;
    p->io.ctx = p;
    uint32_t stored_len = 0;
    const uint8_t *stored = orvs_flash_table_stored(&stored_len);
    orvs_app_init(&p->app, &p->io, stored, stored_len);
    p->app.sticky_status |= p->clk.status;
#ifndef ORVS_QEMU
    /* ~160 B of ORVS_MEASUREMENT + LANDING_TARGET per frame at ~465 frames/s is
     * more than 460800 baud carries (46 kB/s): the board's default output rate
     * is what it does carry. The QEMU twin keeps the app's default, as the host
     * port it is compared with. */
    (void)orvs_app_param_set(&p->app, "ORVS_OUT_RATE", ORVS_PORT_OUT_RATE_HZ);
#endif
    orvs_fault_init(p->app.sysid, p->app.compid, &p->app.tx_status.current_tx_seq);
    report_boot(p, wdg_reset);

    orvs_adc_init(&p->clk);
    beacon_defaults(p);
    uint32_t fault_after = 0;   /* QEMU test hook: fault deliberately after N frames */
    uint32_t linger_ms = 0;     /* QEMU test hook: keep serving the link after the windows */
#ifdef ORVS_QEMU
    /* Test hooks from QEMU's -append: "budget=US" (acquisition time of each replayed
     * segment, instead of its recorded duration), "fault=N". QEMU
     * prefixes the kernel's path, which can be long: a static buffer. */
    static char cmdline[512];
    uint32_t set = 0;
    if (orvs_semihost_cmdline(cmdline, sizeof cmdline) == 0) {
        orvs_replay_set_segment_us(orvs_semihost_arg(cmdline, "budget", 0u));
        fault_after = orvs_semihost_arg(cmdline, "fault", 0u);
        set = orvs_semihost_arg(cmdline, "windows", 0u);
        linger_ms = orvs_semihost_arg(cmdline, "linger", 0u);
        /* "bcn=N base=CM": a beacon table of the first N default entries and its
         * baseline [cm], as a ground station's PARAM_SETs before the first frame */
        uint32_t bcn = orvs_semihost_arg(cmdline, "bcn", 0u);
        (void)orvs_app_param_set(&p->app, "ORVS_BCN_BASE_M",
                                 (float)orvs_semihost_arg(cmdline, "base", 0u) * 0.01f);
        if (bcn != 0u)
            (void)orvs_app_param_set(&p->app, "ORVS_BCN_N", (float)bcn);
    }
    /* The window file's plan applies before the first frame, as in the host port. */
    int plan = orvs_replay_select(set);
    if (plan >= 0 && plan < (int)ORVS_PLAN_COUNT)
        (void)orvs_app_param_set(&p->app, "ORVS_PLAN", (float)plan);
#endif
    orvs_loop_budget_init(&p->lb);

    uint32_t cur = 0;   /* the buffer being acquired */
    int more = orvs_adc_frame_begin(&p->frame[cur]);
    if (more) orvs_acq_start(&p->app.cfg, &p->app.core.plan, &p->frame[cur]);
    while (more) {
        orvs_frame_t *done = &p->frame[cur];
        wait_frame(p, done);
        int overran = orvs_loop_budget_frame(&p->lb, orvs_acq_done_cycles());
        if (overran) orvs_app_count_overrun(&p->app);
        /* the next frame's stages from this one, then its acquisition starts */
        orvs_app_frame_acquired(&p->app, done);
        cur ^= 1u;
        more = orvs_adc_frame_begin(&p->frame[cur]);
        if (more) orvs_acq_start(&p->app.cfg, &p->app.core.plan, &p->frame[cur]);
        /* ... while this one is processed */
        if (fault_after && p->app.n.frames == fault_after) __asm volatile("udf #0");
        orvs_app_on_frame(&p->app, done);
        serve_rx(p);
        uint8_t b = (uint8_t)orvs_button_pressed();
        uint64_t now = orvs_time_us();
        if (b && !p->button_prev) orvs_app_send_status(&p->app, now);   /* a mark in the log */
        p->button_prev = b;
        orvs_app_tick(&p->app, now);
        orvs_iwdg_kick();
        orvs_loop_budget_busy_end(&p->lb);
        p->app.load_percent = p->lb.load_percent;
        leds(p, overran);
    }

    /* Only the QEMU build gets here: serve MAVLink input for linger_ms more (a test
     * talks to the emulated MCU), then final status, drain the link, exit. */
    for (uint64_t end = orvs_time_us() + (uint64_t)linger_ms * 1000u; orvs_time_us() < end;) {
        serve_rx(p);
        orvs_app_tick(&p->app, orvs_time_us());
        orvs_iwdg_kick();
    }
    orvs_app_send_status(&p->app, orvs_time_us());
    orvs_usart_flush();
#ifdef ORVS_QEMU
    orvs_semihost_exit(0u);
#else
    for (;;) {
    }
#endif
}
