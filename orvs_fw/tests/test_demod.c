/* Estimators on synthetic windows of both plans: known amplitudes, phases and
 * beacon frequency offsets of +/-3 %; frequency tracking; the noise estimate
 * against the scatter of the estimates themselves; low-SNR behaviour. */
#include <string.h>

#include "check.h"
#include "orvs/demod.h"
#include "orvs/measure.h"
#include "synth.h"

static void frame_for(orvs_config_t *cfg, int plan, synth_scene_t *sc, uint64_t t0,
                      orvs_frame_t *f)
{
    orvs_config_default(cfg);
    cfg->plan = (uint8_t)plan;
    orvs_plan_state_t ps;
    orvs_plan_init(&ps);
    synth_frame(cfg, &ps, sc, t0, f);
}

static void test_lockin_amplitude_phase_offset(void)
{
    const double offs[3] = {-0.03, 0.0, 0.03};
    for (int plan = 0; plan < 2; plan++)
        for (int io = 0; io < 3; io++)
            for (int ip = 0; ip < 6; ip++) {
                orvs_config_t cfg;
                orvs_frame_t f;
                synth_scene_t sc;
                synth_scene_init(&sc, 3000.0, 1200.0, 500.0, 2500.0);
                sc.freq_hz = 1000.0 * (1.0 + offs[io]);
                sc.phase_rad = ip * 1.047;
                frame_for(&cfg, plan, &sc, 123456789u, &f);
                float fe = orvs_demod_track_freq(&f, 1, 2, cfg.beacon_hz, cfg.freq_tol);
                CHECK_NEAR(fe, sc.freq_hz, 0.002 * sc.freq_hz);
                orvs_pair_est_t ex, ey;
                orvs_demod_lockin(&f, 1, 2, fe, cfg.sat_low, cfg.sat_high, &ex);
                orvs_demod_lockin(&f, 3, 4, fe, cfg.sat_low, cfg.sat_high, &ey);
                CHECK_NEAR(ex.amp[0], 3000.0, 3000.0 * 0.005);
                CHECK_NEAR(ex.amp[1], 1200.0, 1200.0 * 0.005);
                CHECK_NEAR(ey.amp[0], 500.0, 500.0 * 0.005);
                CHECK_NEAR(ey.amp[1], 2500.0, 2500.0 * 0.005);
                /* the ratio is what matters: tighter */
                double xm = (double)((ex.amp[0] - ex.amp[1]) / (ex.amp[0] + ex.amp[1]));
                /* harmonics 11+ alias above the per-channel Nyquist (23.5 kHz per
                 * channel in the simultaneous plan): ~5e-4 left, 0.008 deg */
                CHECK_NEAR(xm, 1800.0 / 4200.0, 8e-4);
                CHECK(ex.saturated == 0);
                CHECK(ex.n[0] >= 40 && ex.n[1] >= 40);
                CHECK_EQ_INT(ex.freq_hz, fe);
            }
}

static void test_lockin_pure_sine_exact(void)
{
    /* Without unmodelled harmonics and noise the fit is exact to float rounding. */
    orvs_config_t cfg;
    orvs_frame_t f;
    synth_scene_t sc;
    synth_scene_init(&sc, 2000.0, 1000.0, 1500.0, 1500.0);
    sc.harmonics = 0;
    sc.freq_hz = 1013.0;
    frame_for(&cfg, ORVS_PLAN_SIMULTANEOUS, &sc, 5000u, &f);
    orvs_pair_est_t e;
    orvs_demod_lockin(&f, 1, 2, 1013.0f, cfg.sat_low, cfg.sat_high, &e);
    CHECK_NEAR(e.amp[0], 2000.0, 1.0);  /* 16-bit rounding of the samples */
    CHECK_NEAR(e.amp[1], 1000.0, 1.0);
    /* noise-free: the estimate is of the 16-bit rounding alone (the fundamental's
     * orthogonal component: one dof, so up to ~10x its mean of ~0.007) */
    CHECK(e.noise_var < 0.1f);
    /* window: two whole periods centred in the frame */
    CHECK_NEAR(e.t_centre_ns, 0.5 * (f.s[0].t_ns + f.s[f.n - 1].t_ns), 25000.0);
}

static void test_rectified(void)
{
    orvs_config_t cfg;
    orvs_frame_t f;
    synth_scene_t sc;
    synth_scene_init(&sc, 3000.0, 1000.0, 2000.0, 2000.0);
    sc.harmonics = 0;
    frame_for(&cfg, ORVS_PLAN_THESIS, &sc, 0u, &f);
    orvs_pair_est_t e;
    orvs_demod_rectified(&f, 1, 2, cfg.sat_low, cfg.sat_high, &e);
    /* mean absolute deviation of a sine: 2A/pi (2.1 periods: within ~2 %) */
    CHECK_NEAR(e.amp[0], 2.0 * 3000.0 / 3.14159265, 0.02 * 1910.0);
    CHECK_NEAR(e.amp[1], 2.0 * 1000.0 / 3.14159265, 0.02 * 637.0);
    /* the waveform shape cancels in the ratio, up to the phase-dependent error of
     * a window that is not whole periods and channels sampled 10.6 us apart
     * (the thesis estimator's limit: ~0.5 %) */
    CHECK_NEAR((e.amp[0] - e.amp[1]) / (e.amp[0] + e.amp[1]), 0.5, 5e-3);
    CHECK_EQ_INT(e.n[0], 99);
    CHECK_EQ_INT(e.n[1], 99);
    CHECK(e.saturated == 0);
    /* band-passed square wave, simultaneous plan */
    synth_scene_init(&sc, 3000.0, 1000.0, 2000.0, 2000.0);
    frame_for(&cfg, ORVS_PLAN_SIMULTANEOUS, &sc, 0u, &f);
    orvs_demod_rectified(&f, 1, 2, cfg.sat_low, cfg.sat_high, &e);
    CHECK_NEAR((e.amp[0] - e.amp[1]) / (e.amp[0] + e.amp[1]), 0.5, 5e-3);
    /* saturation: a sample at 65534 */
    f.s[4].value = 65534;
    orvs_demod_rectified(&f, 1, 2, cfg.sat_low, cfg.sat_high, &e);
    CHECK(e.saturated == 1);
    f.s[4].value = 65533;
    orvs_demod_rectified(&f, 1, 2, cfg.sat_low, cfg.sat_high, &e);
    CHECK(e.saturated == 0);
    f.s[4].value = 1;
    orvs_demod_lockin(&f, 1, 2, 1000.0f, cfg.sat_low, cfg.sat_high, &e);
    CHECK(e.saturated == 1);
}

/* The noise estimate against the actual scatter of the estimates. */
static void noise_check(int estimator, int plan)
{
    const int N = 400;
    double s = 0.0, s2 = 0.0, nv = 0.0;
    orvs_config_t cfg;
    synth_scene_t sc;
    synth_scene_init(&sc, 1000.0, 700.0, 800.0, 800.0);
    sc.noise = 25.0;
    for (int i = 0; i < N; i++) {
        orvs_frame_t f;
        /* fixed phase: the rectified window is not whole periods, so its estimate
         * also moves with the beacon phase (common to both channels, mostly
         * cancelling in Xm); the noise estimate is of the noise alone */
        frame_for(&cfg, plan, &sc, 0u, &f);
        orvs_pair_est_t e;
        if (estimator == ORVS_EST_LOCKIN) {
            orvs_demod_lockin(&f, 1, 2, 1000.0f, cfg.sat_low, cfg.sat_high, &e);
        } else {
            orvs_demod_rectified(&f, 1, 2, cfg.sat_low, cfg.sat_high, &e);
            orvs_demod_rectified_noise(&f, 1, 2, 1000.0f, &e);
        }
        double a = (double)(e.amp[0] + e.amp[1]);
        s += a;
        s2 += a * a;
        nv += (double)e.noise_var;
    }
    double var = s2 / N - (s / N) * (s / N);
    double ratio = (nv / N) / var;
    fprintf(stderr, "  noise est/actual est=%d plan=%d: %.3f\n", estimator, plan, ratio);
    CHECK(ratio > 0.8 && ratio < 1.25);
}

static void test_noise_estimate(void)
{
    noise_check(ORVS_EST_LOCKIN, ORVS_PLAN_SIMULTANEOUS);
    noise_check(ORVS_EST_LOCKIN, ORVS_PLAN_THESIS);
    noise_check(ORVS_EST_RECTIFIED, ORVS_PLAN_SIMULTANEOUS);
    noise_check(ORVS_EST_RECTIFIED, ORVS_PLAN_THESIS);
}

static void test_lockin_low_snr_unbiased(void)
{
    /* Per-sample SNR 1, random beacon phase: the pair-sum projection keeps the
     * mean amplitude close to the truth (a per-channel magnitude would be biased
     * up by noise). */
    const int N = 600;
    double sa = 0.0, sb = 0.0;
    orvs_config_t cfg;
    synth_scene_t sc;
    synth_scene_init(&sc, 40.0, 20.0, 30.0, 30.0);
    sc.noise = 40.0;
    sc.harmonics = 0;
    for (int i = 0; i < N; i++) {
        orvs_frame_t f;
        sc.phase_rad = 0.61 * i;
        frame_for(&cfg, ORVS_PLAN_SIMULTANEOUS, &sc, 0u, &f);
        orvs_pair_est_t e;
        orvs_demod_lockin(&f, 1, 2, 1000.0f, cfg.sat_low, cfg.sat_high, &e);
        sa += (double)e.amp[0];
        sb += (double)e.amp[1];
    }
    fprintf(stderr, "  low SNR mean amps: %.2f %.2f (true 40, 20)\n", sa / N, sb / N);
    CHECK_NEAR(sa / N, 40.0, 4.0);
    CHECK_NEAR(sb / N, 20.0, 4.0);
    CHECK_NEAR((sa - sb) / N, 20.0, 2.0);  /* the difference is unbiased */
}

static void test_track_freq_limits(void)
{
    orvs_config_t cfg;
    orvs_frame_t f;
    synth_scene_t sc;
    synth_scene_init(&sc, 3000.0, 1000.0, 2000.0, 2000.0);
    sc.freq_hz = 1045.0;  /* inside the 5 % tolerance */
    frame_for(&cfg, ORVS_PLAN_SIMULTANEOUS, &sc, 0u, &f);
    float fe = orvs_demod_track_freq(&f, 1, 2, 1000.0f, 0.05f);
    CHECK_NEAR(fe, 1045.0, 3.0);
    const uint8_t ch[4] = {1, 2, 3, 4};
    fe = orvs_demod_track_freq_pairs(&f, ch, 2, 1000.0f, 0.05f, 5);
    CHECK_NEAR(fe, 1045.0, 3.0);
    /* beyond it: clamped to the edge, never outside */
    sc.freq_hz = 1200.0;
    frame_for(&cfg, ORVS_PLAN_SIMULTANEOUS, &sc, 0u, &f);
    fe = orvs_demod_track_freq(&f, 1, 2, 1000.0f, 0.05f);
    CHECK(fe >= 950.0f && fe <= 1050.0f);
    /* no signal at all: the nominal frequency back */
    memset(&f, 0, sizeof f);
    fe = orvs_demod_track_freq(&f, 1, 2, 1000.0f, 0.05f);
    CHECK_EQ_INT(fe, 1000.0f);
}

int main(void)
{
    RUN(test_lockin_amplitude_phase_offset);
    RUN(test_lockin_pure_sine_exact);
    RUN(test_rectified);
    RUN(test_noise_estimate);
    RUN(test_lockin_low_snr_unbiased);
    RUN(test_track_freq_limits);
    return CHECK_DONE();
}
