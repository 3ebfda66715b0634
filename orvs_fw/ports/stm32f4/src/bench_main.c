/* orvs_core_bench.elf: the core and the app exactly as the image links them
 * (same compiler, flags, newlib-nano), with no hardware, for counting their ARM
 * instructions in an emulator (orvs/fwtool/armcount.py runs it in Unicorn).
 * Never flashed. The host writes a frame into g_bench_frame and calls
 * orvs_bench_iteration(), which does what one iteration of the image's loop does
 * with a frame (main.c, acq.c): the plan calls, the next frame's stage decision,
 * orvs_app_on_frame (core + MAVLink packing), the 1 Hz tick. The output bytes are counted, not sent. */
#include <stdint.h>
#include "orvs/multi.h"
#include "orvs/measure.h"
#include "orvs_board.h"
#include "orvs_app/app.h"
#include "usart.h"

void orvs_bench_init(uint32_t estimator, uint32_t plan);
void orvs_bench_iteration(void);
void orvs_bench_multi(uint32_t n_beacons);
void orvs_bench_beacons_init(uint32_t n_beacons, uint32_t windows_averaged);
void orvs_bench_beacons_iteration(void);

static orvs_app_t g_app;
static orvs_app_io_t g_io;
orvs_frame_t g_bench_frame;       /* written by the emulator's host before each call */
volatile uint32_t g_bench_bytes;  /* MAVLink bytes the app produced */
volatile uint32_t g_bench_meas;   /* measurements sent */
float g_bench_freqs[ORVS_MB_MAX];  /* several beacons: their frequencies [Hz], written by the host */
static orvs_pair_est_t g_bench_est[2][ORVS_MB_MAX];
volatile float g_bench_guard;

static void bench_write(void *ctx, const uint8_t *buf, uint16_t len)
{
    (void)ctx;
    (void)buf;
    g_bench_bytes += len;
}

void orvs_bench_init(uint32_t estimator, uint32_t plan)
{
    g_io.write = bench_write;
    g_io.table_store = 0;
    g_io.ctx = 0;
    orvs_app_init(&g_app, &g_io, 0, 0);
    (void)orvs_app_param_set(&g_app, "ORVS_ESTIMATOR", (float)estimator);
    (void)orvs_app_param_set(&g_app, "ORVS_PLAN", (float)plan);
    /* as the board image boots (main.c): the output rate its link carries */
    (void)orvs_app_param_set(&g_app, "ORVS_OUT_RATE", ORVS_PORT_OUT_RATE_HZ);
}

/* One loop iteration on g_bench_frame. The plan is asked for the segments as on
 * the board (its saturation scans run on the frame's samples). */
void orvs_bench_iteration(void)
{
    orvs_segment_t seg;
    orvs_app_plan_begin(&g_app, &seg);
    while (orvs_app_plan_next(&g_app, &g_bench_frame, &seg)) {
    }
    orvs_app_frame_acquired(&g_app, &g_bench_frame);   /* main.c: before the next frame */
    orvs_app_on_frame(&g_app, &g_bench_frame);
    orvs_app_tick(&g_app, g_bench_frame.t0_us);
    g_bench_meas = g_app.n.measurements;
}

/* Several beacons: the joint fit of both stage-3 pairs (X 1/2, Y 3/4) of
 * g_bench_frame at g_bench_freqs[0 .. n_beacons - 1] (core/README.md, "Several
 * beacons"), what the configured multi-beacon mode adds per frame. */
void orvs_bench_multi(uint32_t n_beacons)
{
    float g = 0.0f;
    g += orvs_demod_lockin_multi(&g_bench_frame, 1u, 2u, (int)n_beacons, g_bench_freqs,
                                 ORVS_BOARD_SAT_LOW, ORVS_BOARD_SAT_HIGH, g_bench_est[0]);
    g += orvs_demod_lockin_multi(&g_bench_frame, 3u, 4u, (int)n_beacons, g_bench_freqs,
                                 ORVS_BOARD_SAT_LOW, ORVS_BOARD_SAT_HIGH, g_bench_est[1]);
    g_bench_guard = g;
}

/* Several beacons through the measurement loop (core/README.md "Several
 * beacons"): a beacon table of n_beacons at g_bench_freqs (ids 1..n), then per
 * frame what the pipelined port does with it in the core, orvs_frame_acquired
 * and orvs_process_frame_beacons (the app's MAVLink packing is not in it). */
static orvs_config_t g_mb_cfg;
static orvs_state_t g_mb_st;
static orvs_measurement_t g_mb_out[ORVS_MB_MAX];

void orvs_bench_beacons_init(uint32_t n_beacons, uint32_t windows_averaged)
{
    orvs_config_default(&g_mb_cfg);
    g_mb_cfg.windows_averaged = (uint8_t)windows_averaged;
    g_mb_cfg.beacons.n = (uint8_t)n_beacons;
    for (uint32_t b = 0; b < n_beacons && b < ORVS_MB_MAX; b++) {
        g_mb_cfg.beacons.id[b] = (uint8_t)(b + 1u);
        g_mb_cfg.beacons.freq_hz[b] = g_bench_freqs[b];
    }
    orvs_state_init(&g_mb_cfg, &g_mb_st);
}

void orvs_bench_beacons_iteration(void)
{
    orvs_frame_acquired(&g_mb_cfg, &g_mb_st, &g_bench_frame);
    int k = orvs_process_frame_beacons(&g_mb_cfg, 0, &g_mb_st, &g_bench_frame, g_mb_out);
    g_bench_meas = (uint32_t)k;
    g_bench_bytes = g_mb_st.mb.fit.rebuilds;
}
