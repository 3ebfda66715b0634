/* Several beacons (multi.h) on synthetic windows of the simultaneous plan: two
 * and four beacons on the plan locked to the per-channel rate recover each
 * beacon's pair ratio with the others present; the guard stays at the noise in
 * a steady window and rises when a beacon switches on inside it; bad arguments
 * (no beacons, too many, non-finite or zero frequency, empty frame) leave
 * finite, cleared estimates. Runs under ASan/UBSan in the host build. */
#include <string.h>

#include "check.h"
#include "orvs/multi.h"
#include "orvs/measure.h"
#include "orvs/status.h"
#include "synth.h"

#define NB 4

static uint32_t g_seed = 12345u;  /* the noise's seed (test_loop varies it per frame) */

/* Frames of beacons b = 0 .. nb-1 (scene b at freq[b], X pair amps ax[b] / bx[b]),
 * the sum of each alone less the shared offset; switch_frac in (0, 1): beacon 1
 * only from that fraction of the window on. Returns the per-channel rate [Hz]. */
static double frames_sum(int nb, const double freq[], const double ax[], const double bx[],
                         double noise, double switch_frac, orvs_frame_t *out, double plan_hz,
                         int first_id)
{
    static orvs_frame_t one;  /* large: not on the stack */
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    cfg.plan = ORVS_PLAN_SIMULTANEOUS;
    cfg.beacon_hz = (float)(plan_hz > 0.0 ? plan_hz : freq[0]);
    for (int b = 0; b < nb; b++) {
        synth_scene_t sc;
        synth_scene_init(&sc, ax[b], bx[b], ax[b], bx[b]);
        sc.freq_hz = freq[b];
        sc.phase_rad = 0.7 * (double)(b + first_id) + 0.2;  /* a beacon's phase by its id */
        sc.harmonics = 1;
        sc.noise = (b == 0) ? noise : 0.0;
        sc.rng = g_seed;
        orvs_plan_state_t ps;
        orvs_plan_init(&ps);
        synth_frame(&cfg, &ps, &sc, 1000000000ull, b == 0 ? out : &one);
        if (b == 0)
            continue;
        const uint32_t t_end = one.s[one.n - 1u].t_ns;
        for (uint16_t i = 0; i < out->n; i++) {
            if (b == 1 && switch_frac > 0.0 && (double)one.s[i].t_ns < switch_frac * t_end)
                continue;
            double v = (double)out->s[i].value + (double)one.s[i].value - sc.offset[one.s[i].channel];
            out->s[i].value = (uint16_t)(v < 0.0 ? 0.0 : (v > 65535.0 ? 65535.0 : v));
        }
    }
    uint32_t t1 = 0u, t0 = 0u;
    int seen = 0;
    for (uint16_t i = 0; i < out->n && seen < 2; i++)
        if (out->s[i].channel == 1u) {
            if (seen == 0)
                t0 = out->s[i].t_ns;
            else
                t1 = out->s[i].t_ns;
            seen++;
        }
    return 1e9 / (double)(t1 - t0);
}

static double ratio(const orvs_pair_est_t *e)
{
    return (double)((e->amp[0] - e->amp[1]) / (e->amp[0] + e->amp[1]));
}

static orvs_frame_t g_f;

static void test_locked_plan_separates(void)
{
    double freq[NB] = {1000.0, 0.0, 0.0, 0.0};
    const double ax[NB] = {300.0, 1000.0, 2500.0, 900.0}, bx[NB] = {200.0, 3000.0, 500.0, 900.0};
    double fs = frames_sum(1, freq, ax, bx, 0.0, 0.0, &g_f, 0.0, 0);
    const int divs[NB] = {24, 12, 6, 48};
    for (int nb = 2; nb <= NB; nb += 2) {
        /* lowest first: the plan's frame length follows beacon 0 */
        double f4[NB];
        for (int b = 0; b < nb; b++)
            f4[b] = fs / (double)(nb == 4 ? (int[]){48, 24, 12, 6}[b] : divs[b]);
        double a4[NB], b4[NB];
        for (int b = 0; b < nb; b++) {
            a4[b] = ax[b];
            b4[b] = bx[b];
        }
        frames_sum(nb, f4, a4, b4, 0.0, 0.0, &g_f, 0.0, 0);
        float ff[NB];
        for (int b = 0; b < nb; b++)
            ff[b] = (float)f4[b];
        orvs_pair_est_t e[NB];
        float guard = orvs_demod_lockin_multi(&g_f, 1u, 2u, nb, ff, 2u, 65533u, e);
        double r[NB];
        for (int b = 0; b < nb; b++)
            r[b] = ratio(&e[b]);
        /* each beacon alone on the same schedule: the others' effect (crosstalk)
         * is the difference; its own aliased harmonics bias both alike */
        for (int b = 0; b < nb; b++) {
            frames_sum(1, &f4[b], &a4[b], &b4[b], 0.0, 0.0, &g_f, f4[0], b);
            orvs_pair_est_t e1[NB];
            (void)orvs_demod_lockin_multi(&g_f, 1u, 2u, nb, ff, 2u, 65533u, e1);
            CHECK_NEAR(r[b], ratio(&e1[b]), 2e-4);
            CHECK_NEAR(r[b], (a4[b] - b4[b]) / (a4[b] + b4[b]), 0.015);
        }
        CHECK(guard >= 0.0f && guard < 1.0f);  /* noise-free, steady: quantisation only */
    }
}

static void test_guard_sees_a_switch(void)
{
    double freq[NB] = {1000.0, 0.0, 0.0, 0.0};
    const double ax[NB] = {300.0, 3000.0}, bx[NB] = {200.0, 1000.0};
    double fs = frames_sum(1, freq, ax, bx, 0.0, 0.0, &g_f, 0.0, 0);
    freq[0] = fs / 24.0;
    freq[1] = fs / 12.0;
    const float ff[2] = {(float)freq[0], (float)freq[1]};
    orvs_pair_est_t e[2];
    frames_sum(2, freq, ax, bx, 20.0, 0.0, &g_f, 0.0, 0);
    float steady = orvs_demod_lockin_multi(&g_f, 1u, 2u, 2, ff, 2u, 65533u, e);
    frames_sum(2, freq, ax, bx, 20.0, 0.45, &g_f, 0.0, 0);
    float switched = orvs_demod_lockin_multi(&g_f, 1u, 2u, 2, ff, 2u, 65533u, e);
    CHECK(steady < 16.0f * 400.0f);       /* noise 20 counts: variance 400 */
    CHECK(switched > 100.0f * steady);
}

static void test_bad_arguments(void)
{
    double freq[NB] = {1000.0, 0.0, 0.0, 0.0};
    const double ax[NB] = {300.0}, bx[NB] = {200.0};
    frames_sum(1, freq, ax, bx, 0.0, 0.0, &g_f, 0.0, 0);
    orvs_pair_est_t e[ORVS_MB_MAX + 1];
    memset(e, 0x7f, sizeof e);
    CHECK(orvs_demod_lockin_multi(&g_f, 1u, 2u, 0, (const float[]){1000.0f}, 2u, 65533u, e) == 0.0f);
    const float bad[ORVS_MB_MAX + 1] = {1000.0f, NAN, 0.0f, -5.0f, INFINITY};
    float g = orvs_demod_lockin_multi(&g_f, 1u, 2u, ORVS_MB_MAX + 1, bad, 2u, 65533u, e);
    CHECK(isfinite(g));
    CHECK_NEAR(ratio(&e[0]), 0.2, 2e-3);
    for (int b = 1; b < ORVS_MB_MAX; b++)
        CHECK(e[b].amp[0] == 0.0f && e[b].amp[1] == 0.0f && isfinite(e[b].noise_var));
    g_f.n = 0u;
    g = orvs_demod_lockin_multi(&g_f, 1u, 2u, 1, bad, 2u, 65533u, e);
    CHECK(g == 0.0f && e[0].amp[0] == 0.0f);
}

/* The beacon table's check (config.h): each code from a table one field wrong,
 * the locked pair accepted, and a table ignored while n = 0. */
static void test_table_check(void)
{
    orvs_config_t c;
    orvs_config_default(&c);
    const float fs = c.adc_rate_sps / 4.0f;
    c.beacons.tol = 0.0f;
    CHECK(orvs_config_check(&c) == ORVS_CFG_OK);  /* n = 0: the table is not looked at */
    c.beacons.tol = 1e-4f;
    c.beacons.n = 2u;
    c.beacons.id[0] = 7u;
    c.beacons.id[1] = 9u;
    c.beacons.freq_hz[0] = fs / 24.0f;
    c.beacons.freq_hz[1] = fs / 12.0f;
    CHECK(orvs_config_check(&c) == ORVS_CFG_OK);
    orvs_config_t b = c;
    b.beacons.n = ORVS_MB_MAX + 1u;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_N);
    b = c;
    b.beacons.id[1] = 0u;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_ID);
    b.beacons.id[1] = 7u;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_ID);
    b = c;
    b.beacons.freq_hz[1] = 1.05f * b.beacons.freq_hz[0];  /* closer than 10 % */
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_FREQ);
    b.beacons.freq_hz[1] = 150.0f;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_FREQ);
    b.beacons.freq_hz[1] = NAN;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_FREQ);
    b.beacons.freq_hz[1] = 300.0f;  /* in range, but its window exceeds the fit's buffer */
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_FREQ);
    b = c;
    b.beacons.tol = 0.02f;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_TOL);
    b.beacons.tol = 0.0f;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_TOL);
    b = c;
    b.plan = ORVS_PLAN_THESIS;
    CHECK(orvs_config_check(&b) == ORVS_CFG_E_BEACONS_MODE);
    CHECK(strcmp(orvs_config_field_name(ORVS_CFG_E_BEACONS_ID), "beacons.id") == 0);
}

static orvs_state_t g_st, g_st2;

/* Two beacons of the locked pair through orvs_process_frame_beacons: after the
 * guard's warm-up every frame gives both, in table order with their ids, valid,
 * each at its own ratio; with n = 0 the entry point is orvs_process_frame, byte
 * for byte. */
static void test_loop(void)
{
    double freq[NB] = {1000.0, 0.0, 0.0, 0.0};
    const double ax[NB] = {300.0, 3000.0}, bx[NB] = {200.0, 1000.0};
    double fs = frames_sum(1, freq, ax, bx, 0.0, 0.0, &g_f, 0.0, 0);
    freq[0] = fs / 24.0;
    freq[1] = fs / 12.0;
    orvs_config_t c;
    orvs_config_default(&c);
    c.beacons.n = 2u;
    c.beacons.id[0] = 7u;
    c.beacons.id[1] = 9u;
    c.beacons.freq_hz[0] = (float)freq[0];
    c.beacons.freq_hz[1] = (float)freq[1];
    CHECK(orvs_config_check(&c) == ORVS_CFG_OK);
    orvs_state_init(&c, &g_st);
    orvs_measurement_t out[ORVS_MB_MAX];
    int valid = 0;
    for (int k = 0; k < 24; k++) {
        g_seed = 1000u + (uint32_t)k;
        frames_sum(2, freq, ax, bx, 20.0, 0.0, &g_f, 0.0, 0);
        g_f.t0_us += (uint64_t)k * 2200u;
        g_f.seq = (uint32_t)k;
        int n = orvs_process_frame_beacons(&c, NULL, &g_st, &g_f, out);
        CHECK(n == 2);
        CHECK(out[0].beacon_id == 7u && out[1].beacon_id == 9u);
        for (int b = 0; b < 2; b++) {
            CHECK(isfinite(out[b].xm) && isfinite(out[b].sigma_x) && isfinite(out[b].freq_hz));
            if ((out[b].status & ORVS_ST_INVALID_MASK) == 0u) {
                CHECK(k >= 8);  /* not before the guard has learnt its level */
                valid++;
                CHECK_NEAR(out[b].xm, (ax[b] - bx[b]) / (ax[b] + bx[b]), 0.02);
            }
        }
    }
    CHECK(valid >= 20);  /* the guard learns its level over the first 8 frames */
    g_seed = 12345u;
    orvs_config_default(&c);
    c.beacon_hz = (float)freq[0];
    orvs_state_init(&c, &g_st);
    orvs_state_init(&c, &g_st2);
    for (int k = 0; k < 4; k++) {
        frames_sum(2, freq, ax, bx, 20.0, 0.0, &g_f, 0.0, 0);
        orvs_measurement_t one;
        memset(&one, 0x55, sizeof one);
        memset(out, 0xaa, sizeof out);
        int n1 = orvs_process_frame(&c, NULL, &g_st, &g_f, &one);
        int n2 = orvs_process_frame_beacons(&c, NULL, &g_st2, &g_f, out);
        CHECK(n1 == 1 && n2 == 1 && out[0].beacon_id == 0u);
        CHECK(memcmp(&one, &out[0], sizeof one) == 0);
    }
}

int main(void)
{
    RUN(test_table_check);
    RUN(test_loop);
    RUN(test_locked_plan_separates);
    RUN(test_guard_sees_a_switch);
    RUN(test_bad_arguments);
    return CHECK_DONE();
}
