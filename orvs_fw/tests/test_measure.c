/* The frame -> measurement pipeline: both plans and estimators on clean
 * scenes, stage switching both ways, averaging, calibrated/uncalibrated/corrupt
 * table, time stamps and skew, frequency tracking across frames, and the bad
 * buffers of the issue (all-zero, all-saturated, single-sample, alternating
 * extreme, random): every output field finite, status bits right. */
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "orvs/measure.h"
#include "orvs/ratio.h"
#include "synth.h"

static int all_finite(const orvs_measurement_t *m)
{
    const float v[] = {m->amp[0], m->amp[1], m->amp[2], m->amp[3], m->xm, m->ym,
                       m->angle_x, m->angle_y, m->snr_x, m->snr_y, m->sigma_x, m->sigma_y,
                       m->freq_hz, m->xy_skew_us};
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++)
        if (!isfinite(v[i]))
            return 0;
    return m->xm >= -1.0f && m->xm <= 1.0f && m->ym >= -1.0f && m->ym <= 1.0f &&
           m->sigma_x > 0.0f && m->sigma_y > 0.0f && m->snr_x >= 0.0f && m->snr_y >= 0.0f &&
           m->stage_x <= 3 && m->stage_y <= 3;
}

typedef struct {
    orvs_config_t cfg;
    orvs_state_t st;
    orvs_plan_state_t *ps;
    uint64_t t_ns;
    orvs_frame_t f;
} rig_t;

static void rig_init(rig_t *r, int plan, int est)
{
    orvs_config_default(&r->cfg);
    r->cfg.plan = (uint8_t)plan;
    r->cfg.estimator = (uint8_t)est;
    orvs_state_init(&r->cfg, &r->st);
    r->t_ns = 1000000000ull;
}

/* One frame through plan + pipeline; returns whether a measurement came out. */
static int rig_step(rig_t *r, synth_scene_t *sc, const orvs_caltable_t *tab,
                    orvs_measurement_t *m)
{
    uint64_t t0 = r->t_ns;
    r->t_ns = synth_frame(&r->cfg, &r->st.plan, sc, t0, &r->f);
    return orvs_process_frame(&r->cfg, tab, &r->st, &r->f, m);
}

static void test_clean_simultaneous_lockin(void)
{
    rig_t r;
    rig_init(&r, ORVS_PLAN_SIMULTANEOUS, ORVS_EST_LOCKIN);
    synth_scene_t sc;
    synth_scene_init(&sc, 3000, 1000, 1500, 2500);
    sc.noise = 3.0;
    sc.freq_hz = 1030.0;  /* +3 % free-running beacon */
    orvs_measurement_t m;
    for (int i = 0; i < 30; i++) {
        uint64_t t0 = r.t_ns;
        CHECK_EQ_INT(rig_step(&r, &sc, NULL, &m), 1);
        CHECK(all_finite(&m));
        CHECK_EQ_INT(m.seq, i);
        /* time stamp: centre of the window, us since boot */
        CHECK_NEAR((double)m.t_us, (t0 + r.t_ns) / 2000.0, 30.0);
    }
    CHECK_EQ_INT(m.status, ORVS_ST_UNCALIBRATED);
    CHECK_EQ_INT(m.stage_x, 3);
    CHECK_EQ_INT(m.stage_y, 3);
    CHECK_NEAR(m.amp[0], 3000, 15);
    CHECK_NEAR(m.amp[1], 1000, 15);
    CHECK_NEAR(m.amp[2], 1500, 15);
    CHECK_NEAR(m.amp[3], 2500, 15);
    CHECK_NEAR(m.xm, 0.5, 1.5e-3);
    CHECK_NEAR(m.ym, -0.25, 1.5e-3);
    CHECK_NEAR(m.angle_x, orvs_nominal_angle(&r.cfg, m.xm), 1e-6);
    CHECK_NEAR(m.freq_hz, 1030.0, 1.5);
    CHECK(m.xy_skew_us > 0.0f && m.xy_skew_us <= 100.0f);
    CHECK(m.snr_x > 300.0f && m.snr_y > 300.0f);
    CHECK(m.sigma_x > 0.0f && m.sigma_x < 1e-3f);
    CHECK_EQ_INT(m.estimator, ORVS_EST_LOCKIN);
    CHECK_EQ_INT(m.plan, ORVS_PLAN_SIMULTANEOUS);
    CHECK_EQ_INT(m.windows, 1);
    CHECK(m.n_samples >= 180 && m.n_samples <= 200);
    CHECK_EQ_INT(r.st.frames, 30);
    CHECK_EQ_INT(r.st.bad_frames, 0);
}

static void test_sigma_matches_scatter(void)
{
    /* The reported 1-sigma against the scatter of the angles themselves. */
    for (int est = 0; est < 2; est++) {
        rig_t r;
        rig_init(&r, ORVS_PLAN_SIMULTANEOUS, est);
        synth_scene_t sc;
        synth_scene_init(&sc, 600, 300, 450, 450);
        sc.noise = 30.0;
        orvs_measurement_t m;
        double s = 0, s2 = 0, sig = 0;
        const int N = 400;
        for (int i = 0; i < N + 20; i++) {
            sc.phase_rad = 0.77 * i;
            rig_step(&r, &sc, NULL, &m);
            if (i < 20)
                continue;  /* noise smoothing settles */
            s += (double)m.angle_x;
            s2 += (double)m.angle_x * (double)m.angle_x;
            sig += (double)m.sigma_x;
        }
        double sd = sqrt(s2 / N - (s / N) * (s / N));
        fprintf(stderr, "  est %d: reported sigma / scatter = %.3f\n", est, sig / N / sd);
        CHECK(sig / N > 0.8 * sd && sig / N < 1.25 * sd);
    }
}

static void test_stage_switching_simultaneous(void)
{
    rig_t r;
    rig_init(&r, ORVS_PLAN_SIMULTANEOUS, ORVS_EST_LOCKIN);
    synth_scene_t sc;
    synth_scene_init(&sc, 40000, 20000, 1500, 2500);  /* X saturates stage 3 */
    orvs_measurement_t m;
    rig_step(&r, &sc, NULL, &m);
    CHECK(m.status & ORVS_ST_SAT_X);
    CHECK(!(m.status & ORVS_ST_SAT_Y));
    CHECK_EQ_INT(m.stage_x, 0);
    CHECK(all_finite(&m));
    CHECK_EQ_INT(r.st.plan.stage_x, 2);  /* next frame samples 5/6 */
    CHECK_EQ_INT(r.st.plan.stage_y, 3);
    rig_step(&r, &sc, NULL, &m);
    CHECK(!(m.status & ORVS_ST_INVALID_MASK));
    CHECK_EQ_INT(m.stage_x, 2);
    CHECK_EQ_INT(m.stage_y, 3);
    /* stage-2 amplitudes in stage-3-equivalent counts */
    CHECK_NEAR(m.amp[0], 40000, 40000 * 0.01);
    CHECK_NEAR(m.amp[1], 20000, 20000 * 0.01);
    CHECK_NEAR(m.xm, 1.0 / 3.0, 3e-3);
    CHECK_NEAR(m.ym, -0.25, 2e-3);
    for (int i = 0; i < 5; i++) {
        rig_step(&r, &sc, NULL, &m);
        CHECK_EQ_INT(m.stage_x, 2);  /* no toggling while strong */
    }
    /* beacon weaker: stage 2 excursion x 45 well inside the range -> back to 3 */
    synth_scene_init(&sc, 3000, 1000, 1500, 2500);
    rig_step(&r, &sc, NULL, &m);
    CHECK_EQ_INT(m.stage_x, 2);
    CHECK_EQ_INT(r.st.plan.stage_x, 3);
    rig_step(&r, &sc, NULL, &m);
    CHECK_EQ_INT(m.stage_x, 3);
    CHECK_NEAR(m.xm, 0.5, 2e-3);
    /* both stages saturated */
    synth_scene_init(&sc, 40000 * 45.0, 40000 * 45.0, 1500, 2500);
    rig_step(&r, &sc, NULL, &m);
    rig_step(&r, &sc, NULL, &m);
    CHECK(m.status & ORVS_ST_SAT_X);
    CHECK_EQ_INT(r.st.plan.stage_x, 2);
    CHECK(all_finite(&m));
}

static void test_thesis_plan_pipeline(void)
{
    for (int est = 0; est < 2; est++) {
        rig_t r;
        rig_init(&r, ORVS_PLAN_THESIS, est);
        synth_scene_t sc;
        synth_scene_init(&sc, 40000, 20000, 1500, 2500);
        orvs_measurement_t m;
        for (int i = 0; i < 3; i++)
            CHECK_EQ_INT(rig_step(&r, &sc, NULL, &m), 1);
        /* the stage-2 fallback in the same frame, as the listing does */
        CHECK_EQ_INT(m.stage_x, 2);
        CHECK_EQ_INT(m.stage_y, 3);
        CHECK(!(m.status & ORVS_ST_INVALID_MASK));
        CHECK_NEAR(m.xm, 1.0 / 3.0, 6e-3);
        CHECK_NEAR(m.ym, -0.25, 6e-3);
        /* X from 5/6 in the 2nd window, Y in the 3rd: ~2.1 ms apart */
        CHECK_NEAR(m.xy_skew_us, 2106.0, 30.0);
        CHECK_EQ_INT(m.plan, ORVS_PLAN_THESIS);
        CHECK_EQ_INT(m.estimator, est);
        if (est == ORVS_EST_RECTIFIED)
            CHECK_NEAR(m.freq_hz, 1000.0, 1e-3);  /* not tracked */
    }
}

static void test_averaging(void)
{
    rig_t r;
    rig_init(&r, ORVS_PLAN_SIMULTANEOUS, ORVS_EST_LOCKIN);
    r.cfg.windows_averaged = 4;
    synth_scene_t sc;
    synth_scene_init(&sc, 600, 300, 450, 450);
    sc.noise = 30.0;
    orvs_measurement_t m;
    uint64_t t_first = r.t_ns;
    for (int i = 0; i < 3; i++)
        CHECK_EQ_INT(rig_step(&r, &sc, NULL, &m), 0);
    CHECK_EQ_INT(rig_step(&r, &sc, NULL, &m), 1);
    CHECK_EQ_INT(m.windows, 4);
    CHECK_EQ_INT(m.seq, 0);
    /* centre of the four frames (each frame's centre is that of the whole
     * periods used, the mean of sample (conversion start) times: within half a
     * per-channel sample, 21 us, plus half a conversion of the frame's middle) */
    CHECK_NEAR((double)m.t_us, (t_first + r.t_ns) / 2000.0, 30.0);
    CHECK(m.n_samples > 4 * 180);
    /* noise of a 4-frame mean: SNR up by ~2 against single frames */
    float snr4 = 0.0f;
    for (int i = 0; i < 40; i++) {
        for (int k = 0; k < 4; k++)
            rig_step(&r, &sc, NULL, &m);
        snr4 += m.snr_x / 40.0f;
    }
    rig_t r1;
    rig_init(&r1, ORVS_PLAN_SIMULTANEOUS, ORVS_EST_LOCKIN);
    float snr1 = 0.0f;
    for (int i = 0; i < 40; i++) {
        rig_step(&r1, &sc, NULL, &m);
        snr1 += m.snr_x / 40.0f;
    }
    CHECK_NEAR(snr4 / snr1, 2.0, 0.3);
}

static void write_table(uint8_t *buf, int n, float offset_rad)
{
    memset(buf, 0, 48);
    memcpy(buf, "ORVC", 4);
    buf[4] = 1;
    buf[6] = 48;
    buf[8] = (uint8_t)n;
    buf[10] = (uint8_t)n;
    const float hdr[5] = {-0.8f, 0.8f, -0.8f, 0.8f, 0.261799388f};
    memcpy(buf + 12, hdr, sizeof hdr);  /* host is little-endian in these tests */
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            float xm = -0.8f + 1.6f * (float)i / (float)(n - 1);
            float ym = -0.8f + 1.6f * (float)j / (float)(n - 1);
            float v[2] = {atanf(xm * 0.268f) + offset_rad, atanf(ym * 0.268f) - offset_rad};
            memcpy(buf + 48 + 8 * (j * n + i), v, 8);
        }
    size_t len = (size_t)(48 + 8 * n * n);
    uint32_t crc = orvs_crc32(buf, len);
    memcpy(buf + len, &crc, 4);
}

static void test_calibrated_and_table_status(void)
{
    static uint8_t buf[48 + 8 * 9 * 9 + 4];
    write_table(buf, 9, 0.01f);
    rig_t r;
    rig_init(&r, ORVS_PLAN_SIMULTANEOUS, ORVS_EST_LOCKIN);
    orvs_caltable_t tab;
    CHECK_EQ_INT(orvs_caltable_load(buf, sizeof buf, &r.cfg, &tab), ORVS_CAL_OK);
    synth_scene_t sc;
    synth_scene_init(&sc, 3000, 1000, 1500, 2500);
    orvs_measurement_t m;
    rig_step(&r, &sc, &tab, &m);
    CHECK_EQ_INT(m.status, 0);
    float ax, ay;
    CHECK_EQ_INT(orvs_caltable_lookup(&tab, m.xm, m.ym, &ax, &ay), 0);
    CHECK_NEAR(m.angle_x, ax, 1e-7);
    CHECK_NEAR(m.angle_y, ay, 1e-7);
    CHECK_NEAR(m.angle_x, atanf(0.5f * 0.268f) + 0.01f, 5e-4);
    /* outside the table's grid (|Xm| > 0.8): flagged, nominal angles */
    synth_scene_init(&sc, 3000, 100, 1500, 2500);
    rig_step(&r, &sc, &tab, &m);
    CHECK(m.status & ORVS_ST_OUT_OF_RANGE);
    CHECK(!(m.status & ORVS_ST_UNCALIBRATED));
    CHECK_NEAR(m.angle_x, orvs_nominal_angle(&r.cfg, m.xm), 1e-6);
    /* a table was offered and refused: uncalibrated and corrupt */
    buf[100] ^= 1;
    orvs_caltable_t bad;
    r.st.table_error = orvs_caltable_load(buf, sizeof buf, &r.cfg, &bad);
    CHECK_EQ_INT(r.st.table_error, ORVS_CAL_E_CRC);
    rig_step(&r, &sc, NULL, &m);
    CHECK((m.status & (ORVS_ST_UNCALIBRATED | ORVS_ST_TABLE_CORRUPT)) ==
          (ORVS_ST_UNCALIBRATED | ORVS_ST_TABLE_CORRUPT));
    CHECK(!(m.status & ORVS_ST_INVALID_MASK & ~ORVS_ST_OUT_OF_RANGE));
}

static void no_signal(int est);

static void test_no_signal(void)
{
    for (int est = 0; est < 2; est++)
        no_signal(est);
}

static void no_signal(int est)
{
    rig_t r;
    rig_init(&r, ORVS_PLAN_SIMULTANEOUS, est);
    synth_scene_t sc;
    synth_scene_init(&sc, 0, 0, 3000, 1000);  /* X dark, Y lit */
    sc.noise = 20.0;
    orvs_measurement_t m;
    /* noise alone passes min_snr = 5 with p = e^-12.5 ~ 4e-6 per frame once the
     * noise estimate has its dof, and the dof-aware threshold keeps the first
     * frames (1 dof each) as strict: none of 3000 frames is valid (at min_snr
     * 3 with the pooled noise one axis passed 2.6 % (lockin) / 6.9 % (rectified)) */
    const int N = 3000;
    int flagged = 0;
    for (int i = 0; i < N; i++) {
        rig_step(&r, &sc, NULL, &m);
        flagged += (m.status & ORVS_ST_NO_SIGNAL_X) != 0;
        CHECK(!(m.status & ORVS_ST_NO_SIGNAL_Y));
        CHECK(all_finite(&m));
        if (m.status & ORVS_ST_NO_SIGNAL_X)
            CHECK(m.sigma_x > m.sigma_y);
    }
    fprintf(stderr, "  noise only, est %d: %d of %d frames NO_SIGNAL\n", est, flagged, N);
    CHECK(flagged == N);
}

/* Bad buffers straight into the pipeline (not through a plan). */
static void fill_pattern(orvs_frame_t *f, int n, int kind, uint64_t *rng)
{
    memset(f, 0, sizeof *f);
    f->t0_us = 12345;
    f->n = (uint16_t)n;
    for (int k = 0; k < n && k < ORVS_MAX_SAMPLES; k++) {
        orvs_sample_t *s = &f->s[k];
        const uint8_t order[4] = {1, 3, 2, 4};
        s->channel = order[k % 4];
        s->t_ns = (uint32_t)k * 10638u;
        *rng ^= *rng << 13;
        *rng ^= *rng >> 7;
        *rng ^= *rng << 17;
        switch (kind) {
        case 0: s->value = 0; break;                                  /* all zero */
        case 1: s->value = 65535; break;                              /* all saturated */
        case 2: s->value = (k & 1) ? 65535 : 0; break;                /* alternating extreme */
        case 3: s->value = (uint16_t)(*rng); break;                   /* random values */
        case 4:                                                       /* random everything */
            s->value = (uint16_t)(*rng);
            s->channel = (uint8_t)(*rng >> 16);
            s->t_ns = (uint32_t)(*rng >> 32);
            break;
        case 5: s->value = 32768; break;                              /* flat: no signal */
        default: s->value = (uint16_t)(3 + (*rng % 65530)); break;    /* random, in range */
        }
    }
}

static void test_bad_buffers(void)
{
    uint64_t rng = 0x12345678ull;
    for (int est = 0; est < 2; est++)
        for (int plan = 0; plan < 2; plan++) {
            orvs_config_t cfg;
            orvs_config_default(&cfg);
            cfg.estimator = (uint8_t)est;
            cfg.plan = (uint8_t)plan;
            orvs_state_t st;
            orvs_state_init(&cfg, &st);
            static orvs_frame_t f;
            orvs_measurement_t m;
            const int sizes[5] = {200, 1, 0, 1024, 9};
            for (int kind = 0; kind < 7; kind++)
                for (int si = 0; si < 5; si++) {
                    fill_pattern(&f, sizes[si], kind, &rng);
                    CHECK_EQ_INT(orvs_process_frame(&cfg, NULL, &st, &f, &m), 1);
                    CHECK(all_finite(&m));
                    CHECK(m.status & ORVS_ST_UNCALIBRATED);
                    if (sizes[si] < 32) {
                        /* single sample, empty, too few: malformed, no signal */
                        CHECK(m.status & ORVS_ST_BAD_INPUT);
                        CHECK(m.status & ORVS_ST_NO_SIGNAL_X);
                        CHECK(m.status & ORVS_ST_NO_SIGNAL_Y);
                        CHECK_EQ_INT(m.stage_x, 0);
                        continue;
                    }
                    if (kind <= 2) {
                        CHECK((m.status & (ORVS_ST_SAT_X | ORVS_ST_SAT_Y)) ==
                              (ORVS_ST_SAT_X | ORVS_ST_SAT_Y));
                        CHECK_EQ_INT(m.stage_x, 0);
                        CHECK_EQ_INT(m.stage_y, 0);
                        CHECK(!(m.status & ORVS_ST_BAD_INPUT));
                    }
                    if (kind == 5) {
                        CHECK((m.status & (ORVS_ST_NO_SIGNAL_X | ORVS_ST_NO_SIGNAL_Y)) ==
                              (ORVS_ST_NO_SIGNAL_X | ORVS_ST_NO_SIGNAL_Y));
                        CHECK(!(m.status & (ORVS_ST_SAT_X | ORVS_ST_SAT_Y)));
                        CHECK(!(m.status & ORVS_ST_BAD_INPUT));
                    }
                    if (kind == 4)
                        CHECK(m.status & ORVS_ST_BAD_INPUT);  /* channels out of 1..8 */
                    if (kind == 6)
                        CHECK(!(m.status & (ORVS_ST_SAT_X | ORVS_ST_SAT_Y | ORVS_ST_BAD_INPUT)));
                }
            /* n beyond the buffer, overrun flag, bad config */
            fill_pattern(&f, 200, 6, &rng);
            f.n = 60000;
            orvs_process_frame(&cfg, NULL, &st, &f, &m);
            CHECK(all_finite(&m));
            CHECK(m.status & ORVS_ST_BAD_INPUT);
            fill_pattern(&f, 200, 6, &rng);
            f.flags = ORVS_FRAME_OVERRUN;
            orvs_process_frame(&cfg, NULL, &st, &f, &m);
            CHECK(m.status & ORVS_ST_OVERRUN);
            CHECK(st.bad_frames >= 2);
            orvs_config_t badcfg = cfg;
            badcfg.beacon_hz = INFINITY;
            CHECK_EQ_INT(orvs_process_frame(&badcfg, NULL, &st, &f, &m), 1);
            CHECK(m.status & ORVS_ST_BAD_INPUT);
            CHECK(all_finite(&m));
        }
    /* random frames through averaging, many times */
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    cfg.windows_averaged = 3;
    orvs_state_t st;
    orvs_state_init(&cfg, &st);
    static orvs_frame_t f;
    orvs_measurement_t m;
    for (int i = 0; i < 300; i++) {
        fill_pattern(&f, (int)(rng % 1100), (int)(rng >> 40) % 7, &rng);
        if (orvs_process_frame(&cfg, NULL, &st, &f, &m))
            CHECK(all_finite(&m));
    }
}

static void test_frequency_tracking(void)
{
    for (int plan = 0; plan < 2; plan++) {
        rig_t r;
        rig_init(&r, plan, ORVS_EST_LOCKIN);
        synth_scene_t sc;
        synth_scene_init(&sc, 900, 400, 700, 300);
        sc.noise = 10.0;
        sc.freq_hz = 1000.0;
        orvs_measurement_t m;
        for (int i = 0; i < 20; i++)
            rig_step(&r, &sc, NULL, &m);
        CHECK(r.st.freq_locked);
        CHECK_NEAR(m.freq_hz, 1000.0, 1.0);
        /* the free-running beacon drifts 4 % (within the 5 % tolerance): the phase
         * loop follows it in a few tens of frames, without a new search */
        sc.freq_hz = 1040.0;
        double err = 0.0;
        for (int i = 0; i < 80; i++) {
            rig_step(&r, &sc, NULL, &m);
            CHECK(r.st.freq_locked || i == 0);
            if (i >= 40)
                err = fmax(err, fabs((double)m.freq_hz - 1040.0));
        }
        fprintf(stderr, "  plan %d: max |f - 1040| after settling %.2f Hz\n", plan, err);
        CHECK(err < 1.5);
        CHECK(!(m.status & ORVS_ST_INVALID_MASK));
        /* a 50 ms gap between frames: the phase reference is renewed, not used */
        r.t_ns += 50000000u;
        rig_step(&r, &sc, NULL, &m);
        CHECK_NEAR(m.freq_hz, 1040.0, 1.5);
        /* signal lost: unlocked, the next signal is acquired by a search again */
        synth_scene_t dark;
        synth_scene_init(&dark, 0, 0, 0, 0);
        dark.noise = 10.0;
        /* (the lock goes with the first frame where neither axis passes
         * min_snr: a noise-only frame rarely does) */
        for (int i = 0; i < 10 && r.st.freq_locked; i++)
            rig_step(&r, &dark, NULL, &m);
        CHECK(!r.st.freq_locked);
        sc.freq_hz = 965.0;
        rig_step(&r, &sc, NULL, &m);
        /* the acquisition search (3 points, one parabola) lands within a few Hz,
         * the phase loop closes the rest */
        CHECK_NEAR(r.st.freq_hz, 965.0, 6.0);
        for (int i = 0; i < 20; i++)
            rig_step(&r, &sc, NULL, &m);
        CHECK_NEAR(m.freq_hz, 965.0, 1.0);
        /* a jump beyond the tolerance while locked (another beacon): unlocked by
         * the phase loop's disagreement, then found again by the search */
        sc.freq_hz = 1035.0;
        for (int i = 0; i < 20; i++)
            rig_step(&r, &sc, NULL, &m);
        CHECK_NEAR(m.freq_hz, 1035.0, 1.5);
    }
}

int main(void)
{
    RUN(test_frequency_tracking);
    RUN(test_clean_simultaneous_lockin);
    RUN(test_sigma_matches_scatter);
    RUN(test_stage_switching_simultaneous);
    RUN(test_thesis_plan_pipeline);
    RUN(test_averaging);
    RUN(test_calibrated_and_table_status);
    RUN(test_no_signal);
    RUN(test_bad_buffers);
    return CHECK_DONE();
}
