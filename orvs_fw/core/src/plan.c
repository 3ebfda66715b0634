/* plan.c: acquisition plans, i.e. which channels a frame converts, in what
 * order, for how long. Conversion k of a segment happens at seg_start +
 * k * period_ns, channels round-robin; the port and the simulator both execute
 * these segments, so simulated sample times are the firmware's.
 *
 * thesis: the listing's sequence with its errata fixed: X stage-3 pair (1/2) for
 *   thesis_window_s, the X stage-2 pair (5/6) only if 1/2 saturated, then Y
 *   likewise (3/4, then 7/8). X and Y are ~2.1 ms apart. Segments follow each
 *   other directly: the listing's wait for the next 100 us SysTick before each
 *   pair is an artefact of its busy loop, not a requirement. Each window is
 *   rounded up to whole pairs: 198 conversions, 2.106 ms, 237 Hz for X3 + Y3.
 * simultaneous (default): one segment converting X and Y interleaved as
 *   Xa, Ya, Xb, Yb (e.g. 1, 3, 2, 4), so both axes describe the same instant
 *   (centres one conversion, ~11 us, apart). Stages per axis come from the
 *   previous frame (orvs_stage_next). The window covers sim_periods beacon
 *   periods even at the low end of the frequency tolerance, so the lock-in
 *   always has that many whole periods (the thesis's 2.1 ms for two 1 kHz
 *   periods is the same margin): 200 conversions, 2.13 ms, 470 Hz at 94 ksps. */
#include "orvs/plan.h"

#include <math.h>

#include "orvs/stage.h"
#include "orvs/framescan.h"

static uint32_t conv_period_ns(const orvs_config_t *cfg)
{
    float p = 1e9f / cfg->adc_rate_sps;
    if (!(p >= 1.0f))
        p = 1.0f;
    if (p > 1e7f)
        p = 1e7f;
    return (uint32_t)(p + 0.5f);
}

/* Conversions to cover `seconds`, rounded up to whole round-robin turns and
 * clamped to what a frame holds (orvs_config_check keeps real configs inside). */
static uint32_t conv_for(const orvs_config_t *cfg, float seconds, uint32_t nch, uint32_t max_conv)
{
    float n = ceilf(seconds * cfg->adc_rate_sps / (float)nch - 1e-4f);
    if (!(n >= 1.0f))
        n = 1.0f;
    float lim = (float)(max_conv / nch);
    if (n > lim)
        n = lim;
    return (uint32_t)n * nch;
}

static uint32_t thesis_conv(const orvs_config_t *cfg)
{
    return conv_for(cfg, cfg->thesis_window_s, 2u, ORVS_MAX_SAMPLES / 4u);
}

static float sim_window_s(const orvs_config_t *cfg)
{
    return orvs_config_window_s(cfg);
}

static void pair_segment(const orvs_config_t *cfg, uint8_t axis, uint8_t stage,
                         orvs_segment_t *seg)
{
    seg->nch = 2u;
    seg->ch[0] = orvs_stage_channel(axis, stage, 0u);
    seg->ch[1] = orvs_stage_channel(axis, stage, 1u);
    seg->ch[2] = seg->ch[3] = 0u;
    seg->_pad[0] = seg->_pad[1] = seg->_pad[2] = 0u;
    seg->period_ns = conv_period_ns(cfg);
    seg->n_conv = thesis_conv(cfg);
}

void orvs_plan_init(orvs_plan_state_t *ps)
{
    ps->stage_x = 3u;
    ps->stage_y = 3u;
    ps->step = 0u;
    ps->_pad = 0u;
}

void orvs_plan_begin(const orvs_config_t *cfg, orvs_plan_state_t *ps, orvs_segment_t *seg)
{
    if (ps->stage_x != 2u)
        ps->stage_x = 3u;
    if (ps->stage_y != 2u)
        ps->stage_y = 3u;
    ps->step = 0u;
    if (cfg->plan == (uint8_t)ORVS_PLAN_THESIS) {
        pair_segment(cfg, 0u, 3u, seg);  /* the listing always starts at stage 3 */
        return;
    }
    seg->nch = 4u;
    seg->ch[0] = orvs_stage_channel(0u, ps->stage_x, 0u);
    seg->ch[1] = orvs_stage_channel(1u, ps->stage_y, 0u);
    seg->ch[2] = orvs_stage_channel(0u, ps->stage_x, 1u);
    seg->ch[3] = orvs_stage_channel(1u, ps->stage_y, 1u);
    seg->_pad[0] = seg->_pad[1] = seg->_pad[2] = 0u;
    seg->period_ns = conv_period_ns(cfg);
    seg->n_conv = conv_for(cfg, sim_window_s(cfg), 4u, ORVS_MAX_SAMPLES);
}

int orvs_plan_next(const orvs_config_t *cfg, orvs_plan_state_t *ps, const orvs_frame_t *f,
                   orvs_segment_t *seg)
{
    if (cfg->plan != (uint8_t)ORVS_PLAN_THESIS)
        return 0;
    orvs_pair_scan_t sc;
    switch (ps->step) {
    case 0u: /* X stage 3 done: stage 2 only if it saturated */
        orvs_stage_scan(f, 1u, 2u, cfg->sat_low, cfg->sat_high, &sc);
        if (sc.saturated) {
            ps->step = 1u;
            pair_segment(cfg, 0u, 2u, seg);
            return 1;
        }
        ps->step = 2u;
        pair_segment(cfg, 1u, 3u, seg);
        return 1;
    case 1u: /* X stage 2 done */
        ps->step = 2u;
        pair_segment(cfg, 1u, 3u, seg);
        return 1;
    case 2u: /* Y stage 3 done (erratum fixed: Y's own saturation, not X's) */
        orvs_stage_scan(f, 3u, 4u, cfg->sat_low, cfg->sat_high, &sc);
        if (sc.saturated) {
            ps->step = 3u;
            pair_segment(cfg, 1u, 2u, seg);
            return 1;
        }
        ps->step = 4u;
        return 0;
    default:
        ps->step = 4u;
        return 0;
    }
}

uint32_t orvs_plan_nominal_frame_ns(const orvs_config_t *cfg)
{
    uint32_t p = conv_period_ns(cfg);
    if (cfg->plan == (uint8_t)ORVS_PLAN_THESIS)
        return 2u * thesis_conv(cfg) * p;
    return conv_for(cfg, sim_window_s(cfg), 4u, ORVS_MAX_SAMPLES) * p;
}

void orvs_plan_after_frame(const orvs_config_t *cfg, orvs_plan_state_t *ps, const orvs_frame_t *f)
{
    fs_frame_t s;
    fs_scan(f, &s);
    fs_plan_after(cfg, ps, &s);
}
