/* Acquisition plans: sample schedule, rates, X/Y skew, the thesis sequence with
 * its stage-2 fallbacks, and that every frame fits ORVS_MAX_SAMPLES. */
#include <string.h>

#include "check.h"
#include "orvs/measure.h"
#include "orvs/plan.h"
#include "orvs/stage.h"
#include "synth.h"

static double centre_of(const orvs_frame_t *f, int ch_a, int ch_b)
{
    double s = 0.0;
    int n = 0;
    for (int k = 0; k < f->n; k++)
        if (f->s[k].channel == ch_a || f->s[k].channel == ch_b) {
            s += f->s[k].t_ns;
            n++;
        }
    return n ? s / n : -1.0;
}

static void test_simultaneous_schedule(void)
{
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    CHECK_EQ_INT(cfg.plan, ORVS_PLAN_SIMULTANEOUS);  /* the default plan */
    orvs_plan_state_t ps;
    orvs_plan_init(&ps);
    orvs_segment_t seg;
    orvs_plan_begin(&cfg, &ps, &seg);
    CHECK_EQ_INT(seg.nch, 4);
    CHECK_EQ_INT(seg.ch[0], 1);
    CHECK_EQ_INT(seg.ch[1], 3);
    CHECK_EQ_INT(seg.ch[2], 2);
    CHECK_EQ_INT(seg.ch[3], 4);
    CHECK_EQ_INT(seg.period_ns, 10638);  /* 94 ksps */
    CHECK_EQ_INT(seg.n_conv % 4u, 0);
    /* Two whole periods even at -freq_tol: 2 / (1000 * 0.95) s */
    CHECK(seg.n_conv * seg.period_ns >= 2.0 / 950.0 * 1e9);
    CHECK(seg.n_conv * seg.period_ns < 2.0 / 950.0 * 1e9 + 4 * seg.period_ns);
    uint32_t frame_ns = orvs_plan_nominal_frame_ns(&cfg);
    CHECK_EQ_INT(frame_ns, seg.n_conv * seg.period_ns);
    double rate = 1e9 / frame_ns;
    CHECK(rate >= 200.0);  /* the floor */
    CHECK(rate > 450.0);   /* near the 500 Hz target: 470 Hz */

    orvs_frame_t f;
    synth_scene_t sc;
    synth_scene_init(&sc, 3000, 2000, 2500, 2500);
    orvs_plan_init(&ps);
    uint64_t end = synth_frame(&cfg, &ps, &sc, 1000000u, &f);
    CHECK_EQ_INT(end - 1000000u, frame_ns);
    CHECK_EQ_INT(f.n, seg.n_conv);
    /* conversion k at seg_start + k * period, channels round-robin */
    for (int k = 0; k < f.n; k++) {
        CHECK_EQ_INT(f.s[k].t_ns, (uint32_t)k * seg.period_ns);
        CHECK_EQ_INT(f.s[k].channel, seg.ch[k % 4]);
    }
    double skew_us = (centre_of(&f, 3, 4) - centre_of(&f, 1, 2)) * 1e-3;
    CHECK(skew_us > 0.0 && skew_us <= 100.0);
    CHECK_NEAR(skew_us, seg.period_ns * 1e-3, 0.01);

    /* stage 2 on X only: 5, 3, 6, 4 */
    ps.stage_x = 2;
    orvs_plan_begin(&cfg, &ps, &seg);
    CHECK_EQ_INT(seg.ch[0], 5);
    CHECK_EQ_INT(seg.ch[1], 3);
    CHECK_EQ_INT(seg.ch[2], 6);
    CHECK_EQ_INT(seg.ch[3], 4);
    CHECK_EQ_INT(orvs_plan_next(&cfg, &ps, &f, &seg), 0);
    ps.stage_y = 2;
    orvs_plan_begin(&cfg, &ps, &seg);
    CHECK_EQ_INT(seg.ch[1], 7);
    CHECK_EQ_INT(seg.ch[3], 8);
}

static void test_thesis_schedule(void)
{
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    cfg.plan = ORVS_PLAN_THESIS;
    orvs_plan_state_t ps;
    orvs_plan_init(&ps);
    orvs_frame_t f;
    synth_scene_t sc;
    synth_scene_init(&sc, 3000, 2000, 2500, 2500);
    uint64_t end = synth_frame(&cfg, &ps, &sc, 0u, &f);
    /* X3 pair then Y3 pair, each >= 2.1 ms (the listing's 21 ticks of 100 us) */
    uint32_t per = f.s[1].t_ns - f.s[0].t_ns;
    CHECK_EQ_INT(per, 10638);
    int n12 = 0, n34 = 0, other = 0;
    for (int k = 0; k < f.n; k++) {
        if (f.s[k].channel == 1 || f.s[k].channel == 2)
            n12++;
        else if (f.s[k].channel == 3 || f.s[k].channel == 4)
            n34++;
        else
            other++;
    }
    CHECK_EQ_INT(n12, n34);
    CHECK_EQ_INT(other, 0);
    CHECK(n12 * per >= 2.1e6);
    CHECK(f.s[0].channel == 1 && f.s[1].channel == 2 && f.s[n12].channel == 3);
    CHECK_EQ_INT(end, (uint64_t)orvs_plan_nominal_frame_ns(&cfg));
    double skew_us = (centre_of(&f, 3, 4) - centre_of(&f, 1, 2)) * 1e-3;
    CHECK_NEAR(skew_us, n12 * per * 1e-3, 0.1);  /* ~2.1 ms: the thesis's design limit */
    /* 2 pairs x ~2.1 ms: the measurement rate the thesis quotes for 4 channels */
    double rate = 1e9 / orvs_plan_nominal_frame_ns(&cfg);
    CHECK(rate > 200.0 && rate < 250.0);

    /* X saturated at stage 3: 1/2, then 5/6, then 3/4 */
    synth_scene_init(&sc, 40000, 30000, 2500, 2500);
    orvs_plan_init(&ps);
    synth_frame(&cfg, &ps, &sc, 0u, &f);
    int seen[9] = {0};
    for (int k = 0; k < f.n; k++)
        seen[f.s[k].channel]++;
    CHECK(seen[1] > 0 && seen[5] > 0 && seen[3] > 0 && seen[7] == 0);
    CHECK(f.s[seen[1] + seen[2]].channel == 5);
    /* Y saturated too (erratum: Y's own test, not X's): all four pairs, fits a frame */
    synth_scene_init(&sc, 40000, 30000, 40000, 30000);
    orvs_plan_init(&ps);
    synth_frame(&cfg, &ps, &sc, 0u, &f);
    memset(seen, 0, sizeof seen);
    for (int k = 0; k < f.n; k++)
        seen[f.s[k].channel]++;
    for (int c = 1; c <= 8; c++)
        CHECK(seen[c] > 0);
    CHECK(f.n <= ORVS_MAX_SAMPLES);
    CHECK_EQ_INT(f.n, 4 * (seen[1] + seen[2]));
    /* only Y saturated */
    synth_scene_init(&sc, 2500, 2500, 40000, 30000);
    orvs_plan_init(&ps);
    synth_frame(&cfg, &ps, &sc, 0u, &f);
    memset(seen, 0, sizeof seen);
    for (int k = 0; k < f.n; k++)
        seen[f.s[k].channel]++;
    CHECK(seen[5] == 0 && seen[7] > 0);
}

static void test_config_check(void)
{
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    CHECK_EQ_INT(orvs_config_check(&cfg), ORVS_CFG_OK);
    /* board numbers from hardware/frontend.toml */
    CHECK_NEAR(cfg.beacon_hz, 1000.0, 1e-3);
    CHECK_NEAR(cfg.adc_rate_sps, 94000.0, 1e-3);
    CHECK_EQ_INT(cfg.sat_low, 2);
    CHECK_EQ_INT(cfg.sat_high, 65533);
    CHECK_NEAR(cfg.fov_half_rad, 15.0 * 3.14159265358979 / 180.0, 1e-6);
    CHECK(cfg.freq_tol >= 0.03f);
    orvs_config_t c = cfg;
    c.freq_tol = 0.02f;
    CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_E_FREQ_TOL);
    c = cfg;
    c.beacon_hz = NAN;
    CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_E_BEACON_HZ);
    c = cfg;
    c.estimator = 7;
    CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_E_ESTIMATOR);
    c = cfg;
    c.windows_averaged = 0;
    CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_E_WINDOWS_AVERAGED);
    c = cfg;
    c.sat_low = 70;
    c.sat_high = 60;
    CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_E_SAT_LOW);
    c = cfg;
    c.sim_periods = 12.0f;  /* 12 periods of 1 kHz at 94 ksps do not fit a frame */
    CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_E_SIM_PERIODS);
    c = cfg;
    c.thesis_window_s = 0.004f;  /* four 4 ms windows do not fit */
    CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_E_THESIS_WINDOW_S);
    CHECK(strcmp(orvs_config_field_name(ORVS_CFG_E_FREQ_TOL), "freq_tol") == 0);
    CHECK(strcmp(orvs_config_field_name(-99), "?") == 0);
    /* Every config the check accepts gives frames that fit, for both plans. */
    for (int p = 0; p < 2; p++) {
        c = cfg;
        c.plan = (uint8_t)p;
        c.sim_periods = 4.0f;
        c.thesis_window_s = 0.0025f;
        CHECK_EQ_INT(orvs_config_check(&c), ORVS_CFG_OK);
        orvs_plan_state_t ps;
        orvs_plan_init(&ps);
        orvs_frame_t f;
        synth_scene_t sc;
        synth_scene_init(&sc, 40000, 40000, 40000, 40000);
        synth_frame(&c, &ps, &sc, 0u, &f);
        CHECK(f.n <= ORVS_MAX_SAMPLES);
    }
}

int main(void)
{
    RUN(test_simultaneous_schedule);
    RUN(test_thesis_schedule);
    RUN(test_config_check);
    return CHECK_DONE();
}
