/* Stage selection (the thesis thresholds, both directions with hysteresis) and
 * the ratio, nominal lens model and sigma propagation. */
#include <string.h>

#include "check.h"
#include "orvs/measure.h"
#include "orvs/ratio.h"
#include "orvs/stage.h"
#include "synth.h"

static void pair_frame(orvs_frame_t *f, int n, uint16_t base, uint16_t dev)
{
    memset(f, 0, sizeof *f);
    for (int k = 0; k < n; k++) {
        f->s[k].channel = (uint8_t)(5 + (k & 1));
        f->s[k].t_ns = (uint32_t)(k * 10638);
        f->s[k].value = (uint16_t)((k / 2) % 2 ? base + dev : base - dev);
    }
    f->n = (uint16_t)n;
}

static void test_scan_thresholds(void)
{
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    orvs_frame_t f;
    orvs_pair_scan_t s;
    pair_frame(&f, 40, 32768, 1000);
    orvs_stage_scan(&f, 5, 6, cfg.sat_low, cfg.sat_high, &s);
    CHECK_EQ_INT(s.n[0], 20);
    CHECK_EQ_INT(s.n[1], 20);
    CHECK_EQ_INT(s.min[0], 31768);
    CHECK_EQ_INT(s.max[1], 33768);
    CHECK_NEAR(s.mean[0], 32768.0, 1e-3);
    CHECK(!s.saturated);
    CHECK(orvs_stage_usable(&s));
    /* the listing's test: any sample < 2 or > 65533 */
    const uint16_t vals[4] = {1, 2, 65533, 65534};
    const int sat[4] = {1, 0, 0, 1};
    for (int i = 0; i < 4; i++) {
        f.s[7].value = vals[i];
        orvs_stage_scan(&f, 5, 6, cfg.sat_low, cfg.sat_high, &s);
        CHECK_EQ_INT(s.saturated, sat[i]);
    }
    pair_frame(&f, 10, 32768, 10);  /* 5 per channel: too few */
    orvs_stage_scan(&f, 5, 6, cfg.sat_low, cfg.sat_high, &s);
    CHECK(!orvs_stage_usable(&s));
    CHECK_EQ_INT(orvs_stage_channel(0, 3, 0), 1);
    CHECK_EQ_INT(orvs_stage_channel(1, 3, 1), 4);
    CHECK_EQ_INT(orvs_stage_channel(0, 2, 1), 6);
    CHECK_EQ_INT(orvs_stage_channel(1, 2, 0), 7);
}

static void test_stage_next_hysteresis(void)
{
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    orvs_frame_t f;
    orvs_pair_scan_t s;
    const float half = 0.5f * (float)(cfg.sat_high - cfg.sat_low);
    /* stage 3: saturated -> 2, else stays */
    pair_frame(&f, 40, 32768, 1000);
    orvs_stage_scan(&f, 5, 6, cfg.sat_low, cfg.sat_high, &s);
    CHECK_EQ_INT(orvs_stage_next(&cfg, 3, &s), 3);
    f.s[3].value = 65535;
    orvs_stage_scan(&f, 5, 6, cfg.sat_low, cfg.sat_high, &s);
    CHECK_EQ_INT(orvs_stage_next(&cfg, 3, &s), 2);
    CHECK_EQ_INT(orvs_stage_next(&cfg, 2, &s), 2);  /* stage 2 saturated: stays */
    /* stage 2: excursion x 45 below half the half-range -> back to 3 */
    uint16_t small = (uint16_t)(0.45f * half / cfg.stage_gain_ratio);
    pair_frame(&f, 40, 32768, small);
    orvs_stage_scan(&f, 5, 6, cfg.sat_low, cfg.sat_high, &s);
    CHECK_EQ_INT(orvs_stage_next(&cfg, 2, &s), 3);
    /* between 0.5 and 1.0 of the half range: would not saturate stage 3 now, but
     * stays at 2 (hysteresis) */
    uint16_t mid = (uint16_t)(0.8f * half / cfg.stage_gain_ratio);
    pair_frame(&f, 40, 32768, mid);
    orvs_stage_scan(&f, 5, 6, cfg.sat_low, cfg.sat_high, &s);
    CHECK_EQ_INT(orvs_stage_next(&cfg, 2, &s), 2);
}

static void test_ratio_and_model(void)
{
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    float xm = 9.0f;
    CHECK(orvs_ratio(3.0f, 1.0f, &xm));
    CHECK_NEAR(xm, 0.5, 1e-7);
    CHECK(!orvs_ratio(0.0f, 0.0f, &xm));
    CHECK_EQ_INT(xm, 0.0f);
    CHECK(!orvs_ratio(-1.0f, 0.5f, &xm));
    CHECK(orvs_ratio(2.0f, -0.1f, &xm));  /* noise made one negative: clamped */
    CHECK_EQ_INT(xm, 1.0f);
    CHECK(!orvs_ratio(NAN, 1.0f, &xm));
    CHECK_EQ_INT(xm, 0.0f);
    /* nominal model: Xm = 1 is the edge of the 15 deg design FOV (f = 18.66 mm) */
    CHECK_NEAR(orvs_nominal_angle(&cfg, 1.0f), 15.0 * 3.14159265 / 180.0, 2e-5);
    CHECK_NEAR(orvs_nominal_angle(&cfg, -0.5f), -atan(0.5 * 5.0 / 18.66), 1e-6);
    CHECK_EQ_INT(orvs_nominal_angle(&cfg, NAN), 0.0f);
}

static void test_sigma_monte_carlo(void)
{
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    const float a1 = 1200.0f, a2 = 600.0f, noise_var = 400.0f;  /* var(A1 + A2) */
    const double kf = (double)cfg.detector_half_m / (double)cfg.focal_length_m;
    synth_scene_t sc;
    synth_scene_init(&sc, 0, 0, 0, 0);
    double s = 0.0, s2 = 0.0, sa = 0.0, sa2 = 0.0;
    const int N = 20000;
    double sig_a = sqrt((double)noise_var / 2.0);
    for (int i = 0; i < N; i++) {
        double b1 = (double)a1 + sig_a * synth_gauss(&sc), b2 = (double)a2 + sig_a * synth_gauss(&sc);
        double x = (b1 - b2) / (b1 + b2);
        double ang = atan(x * kf);
        s += x;
        s2 += x * x;
        sa += ang;
        sa2 += ang * ang;
    }
    double sd = sqrt(s2 / N - (s / N) * (s / N));
    double sda = sqrt(sa2 / N - (sa / N) * (sa / N));
    float sig = orvs_ratio_sigma(a1, a2, noise_var);
    CHECK_NEAR(sig, sd, 0.03 * sd);
    float sxm = (a1 - a2) / (a1 + a2);
    CHECK_NEAR(orvs_angle_sigma(&cfg, sxm, sig), sda, 0.03 * sda);
    CHECK_EQ_INT(orvs_ratio_sigma(0.0f, 0.0f, 1.0f), ORVS_SIGMA_MAX);
    CHECK_EQ_INT(orvs_ratio_sigma(1.0f, 1.0f, NAN), ORVS_SIGMA_MAX);
    CHECK(orvs_angle_sigma(&cfg, 0.0f, INFINITY) == ORVS_SIGMA_MAX);
}

int main(void)
{
    RUN(test_scan_thresholds);
    RUN(test_stage_next_hysteresis);
    RUN(test_ratio_and_model);
    RUN(test_sigma_monte_carlo);
    return CHECK_DONE();
}
