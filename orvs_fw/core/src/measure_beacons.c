/* measure_beacons.c: several beacons through the measurement loop
 * (orvs_process_frame_beacons, measure.h; core/README.md "Several beacons").
 *
 * Per frame: the frame checked and scanned as in measure.c, each axis's stage
 * chosen from what was sampled (the sum of the beacons decides saturation), all
 * configured beacons fitted jointly on each usable axis (multifit.c, through the
 * cached factorisation in st->mb.fit), the window refused per axis when its guard
 * comb shows a beacon switching, then per beacon: its noise smoothed per axis,
 * its frequency tracked, its amplitudes averaged; every cfg->windows_averaged
 * frames one measurement per beacon with its id and its own status.
 * The single-beacon path (measure.c) is not touched: with beacons.n == 0 this
 * file only calls orvs_process_frame. */
#include "orvs/measure.h"

#include <math.h>
#include <string.h>

#include "orvs/multi.h"
#include "measure_priv.h"

#define NOISE_ALPHA 0.03125f  /* as measure.c: running mean, then exponential over ~63 frames */
#define TWO_PI_F 6.28318531f

/* Identity (README "Identity"): the joint fit's switch test (multi.h,
 * orvs_demod_lockin_multi_fit: each beacon's whole window against twice its
 * first half). A window whose statistic exceeds GUARD_LIMIT x its smoothed
 * level is refused on that axis for every beacon (in a steady window the
 * statistic is the largest of the beacons' chi2(4)/4: 16 x its mean is never
 * reached by noise, e^-30). The level is learnt over the first GUARD_WARM
 * frames after a reset (power-up, table or stage change), during which the
 * axis is refused: nothing yet tells a switching window from a steady one. */
#define GUARD_LIMIT 8.0f
#define GUARD_WARM 8u

/* Frequency tracking. The table's tolerance (crystal beacons, 1e-4) is far
 * inside what one frame's phase can resolve (at SNR 20 one frame-to-frame
 * phase difference over 4 ms measures the frequency to ~3 Hz, the tolerance is
 * 0.1 Hz at 1 kHz), so the tracker measures the phase advance from an anchor
 * frame held up to TRK_GAP_S (0.2 s): unambiguous while the frequency error
 * times the gap stays below half a cycle, which the prior (within +/- tol of
 * the nominal) guarantees up to 0.2 / (tol f) (0.51 s at 3.9 kHz, 1e-4). Each
 * update is weighted by its information (2 pi gap SNR)^2 / 2 [1/Hz^2], the
 * accumulated information decays by TRK_DECAY per update (a slowly drifting
 * clock is followed), and the estimate is clamped to nominal x (1 +/- tol). */
#define TRK_GAP_S 0.2f
#define TRK_DECAY 0.015625f
/* The fit follows the tracked frequency in steps of FIT_STEP x nominal (20 ppm:
 * 7e-4 deg of crosstalk by the README's 0.007 deg per 100 ppm), so the cached
 * factorisation is rebuilt rarely, not every frame. */
#define FIT_STEP 2e-5f

static void beacons_reset(const orvs_config_t *cfg, orvs_beacons_state_t *mb)
{
    memset(mb, 0, sizeof *mb);
    mb->table = cfg->beacons;
    for (int b = 0; b < cfg->beacons.n; b++) {
        mb->b[b].freq_hz = cfg->beacons.freq_hz[b];
        mb->b[b].fit_hz = cfg->beacons.freq_hz[b];
    }
}

static int same_table(const orvs_beacon_table_t *a, const orvs_beacon_table_t *b)
{
    if (a->n != b->n || a->tol != b->tol)
        return 0;
    for (int i = 0; i < a->n; i++)
        if (a->id[i] != b->id[i] || a->freq_hz[i] != b->freq_hz[i])
            return 0;
    return 1;
}

/* Switch test of one axis: 1 when this window is refused. Updates the smoothed
 * level with windows that are not. */
static int guard_refuses(orvs_beacons_state_t *mb, int axis, uint8_t stage, float g)
{
    if (!(g > 0.0f) || !isfinite(g))
        return 0;  /* no test (odd number of periods: refused by orvs_config_check) */
    if (mb->guard_stage[axis] != stage || !(mb->guard_var[axis] > 0.0f) ||
        !isfinite(mb->guard_var[axis])) {
        mb->guard_var[axis] = g;
        mb->guard_stage[axis] = stage;
        mb->guard_n[axis] = 1u;
        return 1;
    }
    if (mb->guard_n[axis] >= GUARD_WARM && g > GUARD_LIMIT * mb->guard_var[axis])
        return 1;
    float gain = 1.0f / (float)(mb->guard_n[axis] + 1u);
    if (gain < NOISE_ALPHA)
        gain = NOISE_ALPHA;
    if (mb->guard_n[axis] < 0xFFFFu)
        mb->guard_n[axis]++;
    mb->guard_var[axis] += gain * (g - mb->guard_var[axis]);
    return mb->guard_n[axis] <= GUARD_WARM;
}

/* One beacon's frequency from the phase advance since its anchor frame. */
static void track(const orvs_config_t *cfg, int b, orvs_beacon_state_t *bs, const orvs_frame_t *f,
                  const orvs_pair_est_t *e, int axis, uint8_t stage, float snr)
{
    const float nom = cfg->beacons.freq_hz[b], tol = cfg->beacons.tol;
    const uint64_t t = f->t0_us * 1000u + e->t_ref_ns;
    float gap_max = 0.2f / (tol * nom);
    if (gap_max > TRK_GAP_S)
        gap_max = TRK_GAP_S;
    const float dt = (float)(t - bs->pll_t_ns) * 1e-9f;
    if (!bs->pll_valid || bs->pll_axis != (uint8_t)axis || bs->pll_stage != stage ||
        t <= bs->pll_t_ns || !(dt <= gap_max)) {
        bs->pll_valid = 1u;  /* a new anchor: the estimate and its information kept */
        bs->pll_axis = (uint8_t)axis;
        bs->pll_stage = stage;
        bs->pll_t_ns = t;
        bs->pll_phase = e->phase_rad;
        return;
    }
    /* the residual phase against the estimate, wrapped to (-pi, pi] */
    /* cycles predicted, less their whole number (dt <= 0.2 s: < 2000 cycles, an
     * int conversion, not libm's fmodf / roundf) */
    const float cyc = bs->freq_hz * dt;
    float r = e->phase_rad - bs->pll_phase - TWO_PI_F * (cyc - (float)(int32_t)cyc);
    const float nr = r / TWO_PI_F;
    r -= TWO_PI_F * (float)(int32_t)(nr >= 0.0f ? nr + 0.5f : nr - 0.5f);
    const float fm = bs->freq_hz + r / (TWO_PI_F * dt);
    if (!isfinite(fm) || fabsf(fm - nom) > 2.0f * tol * nom) {
        bs->pll_valid = 0u;  /* not this beacon's clock (a phase jump): a new anchor next */
        return;
    }
    const float w = 0.5f * (TWO_PI_F * dt * snr) * (TWO_PI_F * dt * snr);
    bs->trk_info *= 1.0f - TRK_DECAY;
    const float tot = bs->trk_info + w;
    if (tot > 0.0f && isfinite(tot)) {
        bs->freq_hz += (w / tot) * (fm - bs->freq_hz);
        bs->trk_info = tot;
    }
    const float lo = nom * (1.0f - tol), hi = nom * (1.0f + tol);
    if (!(bs->freq_hz >= lo))
        bs->freq_hz = lo;
    if (bs->freq_hz > hi)
        bs->freq_hz = hi;
    if (bs->pll_n < 0xFFu)
        bs->pll_n++;
}

/* Locked: the tracked frequency known to better than the tolerance. */
static int freq_locked(const orvs_config_t *cfg, int b, const orvs_beacon_state_t *bs)
{
    const float s = cfg->beacons.tol * cfg->beacons.freq_hz[b];
    return bs->pll_n > 0u && bs->trk_info * s * s > 1.0f;
}

/* One beacon's measurement from its average (measure.c's output step). */
static void output_beacon(const orvs_config_t *cfg, const orvs_caltable_t *table,
                          orvs_state_t *st, int b, uint32_t frame_status, const axis_t ax[2],
                          orvs_measurement_t *out)
{
    orvs_beacon_state_t *bs = &st->mb.b[b];
    uint32_t status = frame_status | bs->acc_status;
    memset(out, 0, sizeof *out);
    float amp[4], noise[2], xm[2], sig_xm[2], snr[2];
    uint8_t stage[2];
    for (int i = 0; i < 2; i++) {
        const float w = bs->acc_w[i];
        if (w > 0.0f) {
            amp[2 * i] = bs->acc_amp[2 * i] / w;
            amp[2 * i + 1] = bs->acc_amp[2 * i + 1] / w;
            noise[i] = bs->acc_noise[i] / w / w;  /* variance of a mean of w frames */
            stage[i] = bs->acc_stage[i];
        } else {
            /* never usable (as measure.c: this frame's axis says why) */
            amp[2 * i] = amp[2 * i + 1] = 0.0f;
            noise[i] = 0.0f;
            stage[i] = 0u;
            if (ax[i].has_pair && !ax[i].usable)
                status |= i ? ORVS_ST_SAT_Y : ORVS_ST_SAT_X;
            else
                status |= i ? ORVS_ST_NO_SIGNAL_Y : ORVS_ST_NO_SIGNAL_X;
        }
        for (int c = 0; c < 2; c++)
            amp[2 * i + c] = finite_or(amp[2 * i + c], 0.0f, &status);
        noise[i] = finite_or(noise[i], 0.0f, &status);
        snr[i] = snr_of(amp[2 * i], amp[2 * i + 1], noise[i]);
        const int weak = snr[i] < det_threshold(cfg, bs->noise_n[i]);
        if (!orvs_ratio(amp[2 * i], amp[2 * i + 1], &xm[i]) || weak || !(w > 0.0f))
            status |= i ? ORVS_ST_NO_SIGNAL_Y : ORVS_ST_NO_SIGNAL_X;
        sig_xm[i] = orvs_ratio_sigma(amp[2 * i], amp[2 * i + 1], noise[i]);
    }
    float ang_x, ang_y;
    ratio_angles(cfg, table, st->table_error, xm, &ang_x, &ang_y, &status);
    if (!freq_locked(cfg, b, bs))
        status |= ORVS_ST_FREQ_UNLOCKED;
    const float n = (float)st->mb.acc_n;
    fill_axes(cfg, amp, xm, ang_x, ang_y, snr, sig_xm, out, &status);
    out->freq_hz = finite_or(bs->acc_freq_hz / n, cfg->beacons.freq_hz[b], &status);
    out->xy_skew_us = finite_or(st->mb.acc_skew_us / n, 0.0f, &status);
    const float dt = st->mb.acc_dt_us / n;
    out->t_us = st->mb.acc_t_us + ((dt >= 0.0f && dt < 1.8e19f) ? (uint64_t)(dt + 0.5f) : 0u);
    out->seq = st->out_seq++;
    out->n_samples =
        st->mb.acc_samples > 0xFFFFu ? (uint16_t)0xFFFFu : (uint16_t)st->mb.acc_samples;
    out->stage_x = (status & ORVS_ST_SAT_X) ? 0u : stage[0];
    out->stage_y = (status & ORVS_ST_SAT_Y) ? 0u : stage[1];
    out->estimator = cfg->estimator;
    out->plan = cfg->plan;
    out->windows = st->mb.acc_n;
    out->beacon_id = cfg->beacons.id[b];
    out->status = status;
}

/* The several-beacon frame (beacons.n > 0). Not inlined into the entry point, so
 * the single-beacon path's stack (entry -> orvs_process_frame) does not carry
 * this frame's buffers. */
__attribute__((noinline)) static int beacons_frame(const orvs_config_t *cfg,
                                                   const orvs_caltable_t *table,
                                                   orvs_state_t *st, const orvs_frame_t *f,
                                                   orvs_measurement_t out[ORVS_MB_MAX])
{
    /* checked when it changed (a table's check is ~600 cycles a frame, 0.1 % of
     * the M4; the single path checks every frame) */
    if (!(st->mb.checked_valid && memcmp(&st->mb.checked, cfg, sizeof *cfg) == 0)) {
        st->mb.checked_valid = 0u;
        if (orvs_config_check(cfg) == ORVS_CFG_OK) {
            st->mb.checked = *cfg;
            st->mb.checked_valid = 1u;
        }
    }
    if (!st->mb.checked_valid) {
        bad_config(st, cfg, f, &out[0]);
        st->out_seq++;
        st->frames++;
        st->bad_frames++;
        return 1;
    }
    orvs_beacons_state_t *mb = &st->mb;
    if (!same_table(&mb->table, &cfg->beacons))
        beacons_reset(cfg, mb);
    const int nb = cfg->beacons.n;

    uint32_t fst = 0u;  /* this frame's status (every beacon's) */
    if (f->n > ORVS_MAX_SAMPLES)
        fst |= ORVS_ST_BAD_INPUT;
    const uint16_t nv = f->n > ORVS_MAX_SAMPLES ? (uint16_t)ORVS_MAX_SAMPLES : f->n;
    for (uint16_t k = 0; k < nv; k++) {
        if (f->s[k].channel < 1u || f->s[k].channel > ORVS_NUM_CHANNELS) {
            fst |= ORVS_ST_BAD_INPUT;
            break;
        }
    }
    if (f->flags & ORVS_FRAME_OVERRUN)
        fst |= ORVS_ST_OVERRUN;
    /* orvs_frame_acquired's scan of this frame, else scanned here into the same
     * place (no second scan buffer on the stack) */
    if (!(st->scan_valid && st->scan_seq == f->seq && st->scan_t0_us == f->t0_us &&
          st->scan.nv == nv))
        fs_scan(f, &st->scan);
    const fs_frame_t *fsp = &st->scan;
    st->scan_valid = 0u;
    axis_t ax[2];
    uint32_t ast = 0u;  /* SAT / NO_SIGNAL of the axes themselves */
    choose_stage(cfg, st, fsp, 0u, &ax[0], &ast);
    choose_stage(cfg, st, fsp, 1u, &ax[1], &ast);
    fst |= ast & ORVS_ST_BAD_INPUT;
    fs_plan_after(cfg, &st->plan, fsp);

    /* The joint fit per usable axis; the guard decides whether the window counts. */
    float fit_hz[ORVS_MB_MAX];
    for (int b = 0; b < nb; b++)
        fit_hz[b] = mb->b[b].fit_hz;
    orvs_pair_est_t est[2][ORVS_MB_MAX];
    int use[2] = {0, 0}, refused[2] = {0, 0};
    for (int i = 0; i < 2; i++) {
        if (!ax[i].usable)
            continue;
        const float g = orvs_demod_lockin_multi_fit(f, fsp, ax[i].ch[0], ax[i].ch[1], nb, fit_hz,
                                                    cfg->sat_low, cfg->sat_high, &mb->fit, est[i]);
        if (g < 0.0f) {
            fst |= ORVS_ST_BAD_INPUT;  /* not the plan's uniform sampling: not fitted */
            continue;
        }
        use[i] = 1;
        refused[i] = guard_refuses(mb, i, ax[i].stage, g);
    }

    /* Frame centre and skew from the pairs fitted (the beacons share them). */
    float cx = use[0] ? est[0][0].t_centre_ns : 0.0f, cy = use[1] ? est[1][0].t_centre_ns : 0.0f;
    float centre_ns = use[0] && use[1] ? 0.5f * (cx + cy) : (use[0] ? cx : cy);
    float skew_us = use[0] && use[1] ? (cy - cx) * 1e-3f : 0.0f;
    if (!(centre_ns >= 0.0f && centre_ns < 4.3e9f))
        centre_ns = 0.0f;
    if (!isfinite(skew_us))
        skew_us = 0.0f;
    const uint64_t t_frame = f->t0_us + (uint64_t)(centre_ns * 1e-3f + 0.5f);

    if (mb->acc_n == 0u) {
        for (int b = 0; b < nb; b++) {
            orvs_beacon_state_t *bs = &mb->b[b];
            memset(bs->acc_amp, 0, sizeof bs->acc_amp);
            bs->acc_w[0] = bs->acc_w[1] = 0.0f;
            bs->acc_noise[0] = bs->acc_noise[1] = 0.0f;
            bs->acc_freq_hz = 0.0f;
            bs->acc_status = 0u;
            bs->acc_stage[0] = bs->acc_stage[1] = 0u;
        }
        mb->acc_status = 0u;
        mb->acc_dt_us = mb->acc_skew_us = 0.0f;
        mb->acc_samples = 0u;
        mb->acc_t_us = t_frame;
    }
    mb->acc_status |= fst & (ORVS_ST_BAD_INPUT | ORVS_ST_OVERRUN);

    for (int b = 0; b < nb; b++) {
        orvs_beacon_state_t *bs = &mb->b[b];
        float snr_frame[2] = {0.0f, 0.0f};
        for (int i = 0; i < 2; i++) {
            if (!use[i])
                continue;
            if (refused[i]) {
                bs->acc_status |= ORVS_ST_SWITCHING;
                continue;
            }
            const orvs_pair_est_t *e = &est[i][b];
            const float gsr = ax[i].stage == 2u ? cfg->stage_gain_ratio : 1.0f;
            const float a0 = e->amp[0] * gsr, a1 = e->amp[1] * gsr;
            const float noise = e->noise_var * gsr * gsr;
            const float scale =
                (e->noise_scale > 0.0f && isfinite(e->noise_scale)) ? e->noise_scale : 1.0f;
            const float nu = noise / scale;
            if (bs->noise_stage[i] != ax[i].stage || !(bs->noise_var[i] > 0.0f) ||
                !isfinite(bs->noise_var[i])) {
                bs->noise_var[i] = nu;
                bs->noise_stage[i] = ax[i].stage;
                bs->noise_n[i] = 1u;
            } else {
                float gain = 1.0f / (float)(bs->noise_n[i] + 1u);
                if (gain < NOISE_ALPHA)
                    gain = NOISE_ALPHA;
                if (bs->noise_n[i] < 0xFFFFu)
                    bs->noise_n[i]++;
                bs->noise_var[i] += gain * (nu - bs->noise_var[i]);
            }
            if (!isfinite(bs->noise_var[i]))
                bs->noise_var[i] = 0.0f;
            const float nsm = bs->noise_var[i] * scale;
            snr_frame[i] = snr_of(a0, a1, nsm);
            bs->acc_amp[2 * i] += a0;
            bs->acc_amp[2 * i + 1] += a1;
            bs->acc_w[i] += 1.0f;
            bs->acc_noise[i] += nsm;
            bs->acc_stage[i] = ax[i].stage;
        }
        /* tracking on the anchor's axis while it sees the beacon, else the other */
        int ti = -1;
        const int pa = bs->pll_axis;
        if (bs->pll_valid && use[pa] && !refused[pa] && snr_frame[pa] >= cfg->min_snr)
            ti = pa;
        else
            for (int i = 0; i < 2; i++)
                if (use[i] && !refused[i] && snr_frame[i] >= cfg->min_snr &&
                    (ti < 0 || snr_frame[i] > snr_frame[ti]))
                    ti = i;
        if (ti >= 0)
            track(cfg, b, bs, f, &est[ti][b], ti, ax[ti].stage, snr_frame[ti]);
        bs->acc_freq_hz += bs->fit_hz;
    }
    mb->acc_dt_us += (float)(t_frame - mb->acc_t_us);
    mb->acc_skew_us += skew_us;
    for (int i = 0; i < 2; i++)
        if (use[i])
            mb->acc_samples += (uint32_t)est[i][0].n[0] + est[i][0].n[1];
    mb->acc_n++;
    st->frames++;
    if (fst & (ORVS_ST_BAD_INPUT | ORVS_ST_OVERRUN))
        st->bad_frames++;
    /* the fit follows the tracked frequency in steps (a rebuild of the factorisation) */
    for (int b = 0; b < nb; b++) {
        orvs_beacon_state_t *bs = &mb->b[b];
        if (fabsf(bs->freq_hz - bs->fit_hz) > FIT_STEP * cfg->beacons.freq_hz[b])
            bs->fit_hz = bs->freq_hz;
    }
    if (mb->acc_n < cfg->windows_averaged)
        return 0;
    for (int b = 0; b < nb; b++)
        output_beacon(cfg, table, st, b, mb->acc_status, ax, &out[b]);
    mb->acc_n = 0u;
    return nb;
}

int orvs_process_frame_beacons(const orvs_config_t *cfg, const orvs_caltable_t *table,
                               orvs_state_t *st, const orvs_frame_t *f,
                               orvs_measurement_t out[ORVS_MB_MAX])
{
    if (cfg->beacons.n != 0u)
        return beacons_frame(cfg, table, st, f, out);
    /* the single-beacon mode: orvs_process_frame itself (its measurement carries
     * beacon_id 0: it clears the whole measurement) */
    return orvs_process_frame(cfg, table, st, f, &out[0]);
}
