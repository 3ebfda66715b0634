/* measure.c: one frame -> (every windows_averaged frames) one measurement.
 * Owns the order of the pipeline and everything that carries across frames:
 * validate the frame, pick each axis's stage from what was sampled (stage 3,
 * else stage 2, else saturated), track the beacon frequency (lock-in), estimate
 * the pair amplitudes (stage-2 ones in stage-3-equivalent counts), smooth the
 * noise per axis, average in amplitude, then ratio, angles (table or nominal
 * model), SNR, 1-sigma and status bits. The last step checks every float with
 * isfinite, so no NaN or Inf leaves the core whatever the input. */
#include "orvs/measure.h"

#include <math.h>
#include <string.h>

#include "orvs/demod.h"
#include "orvs/ratio.h"
#include "orvs/stage.h"
#include "demod_fs.h"
#include "orvs/framescan.h"
#include "fmath.h"
#include "measure_priv.h"

/* Noise smoothing: a running mean, then exponential over ~63 frames. The
 * per-frame estimate of the (mostly fundamental) amplitude noise has ~1-2 dof,
 * so this leaves ~9 % in the reported sigma. */
#define NOISE_ALPHA 0.03125f
#define FREQ_ALPHA 0.125f    /* frequency loop gain per frame once locked (phase errors from aliased harmonics: ~0.1 Hz per update) */

void orvs_state_init(const orvs_config_t *cfg, orvs_state_t *st)
{
    memset(st, 0, sizeof *st);
    orvs_plan_init(&st->plan);
    st->freq_hz = cfg->beacon_hz;
}



/* Beacon frequency. Acquisition (no lock): a search over +/- freq_tol. Locked:
 * the phase of the pair sum's fundamental advances by 2 pi f dt between frames,
 * so the phase difference against the prediction at the frequency in use
 * measures the error (a PLL, no extra fits). Unambiguous while |error| dt < 1/2:
 * the acquisition leaves < ~6 Hz, so reference gaps up to PLL_MAX_GAP_NS (25 ms,
 * +/-20 Hz) are safe; a longer gap only renews the reference. The loop gain
 * starts at 1 and falls to FREQ_ALPHA (a running mean, then an exponential one). */
#define PLL_MAX_GAP_NS 25000000u
#define TWO_PI_F 6.28318531f
/* Once locked, a phase advance implying a frequency further from the tracked one
 * than the gate is a beacon phase jump (or a bad reference), not a frequency
 * change: the reference is renewed and the frequency kept (a jump of 0.5 rad
 * otherwise pulled it 9 Hz off and Xm by 7e-4). The gate: PLL_GATE_SIGMAS x the
 * measurement's own noise (phase noise ~ 1/SNR per frame), at least
 * PLL_GATE_MIN_HZ. A frequency step instead shows the same new frequency in two
 * gated updates in a row: taken, the gain schedule restarted. PLL_MAX_MISSES
 * disagreeing ones in a row: search again. The first update after an
 * acquisition takes anything within the tolerance (its residual is ~1.5 Hz). */
#define PLL_GATE_MIN_HZ 0.5f
#define PLL_GATE_SIGMAS 5.0f
#define PLL_MAX_MISSES 3u

static void acquire_freq(const orvs_config_t *cfg, orvs_state_t *st, const orvs_frame_t *f,
                         const axis_t ax[2], const float snr[2])
{
    /* The stronger axis only, 3 points (-tol, 0, +tol) and the parabola's vertex:
     * within ~1 Hz (the two-period main lobe is ~ +/-470 Hz wide, nearly a
     * parabola over +/-50 Hz); the phase loop does the rest. */
    int i = (ax[0].usable && (!ax[1].usable || snr[0] >= snr[1])) ? 0 : 1;
    if (!ax[i].usable)
        return;
    st->freq_hz = orvs_demod_track_freq_pairs(f, ax[i].ch, 1u, cfg->beacon_hz, cfg->freq_tol, 3u);
}

static void clamp_freq(const orvs_config_t *cfg, orvs_state_t *st)
{
    float lo = cfg->beacon_hz * (1.0f - cfg->freq_tol), hi = cfg->beacon_hz * (1.0f + cfg->freq_tol);
    if (!(st->freq_hz >= lo))
        st->freq_hz = lo;  /* NaN too */
    if (st->freq_hz > hi)
        st->freq_hz = hi;
}

static void pll_update(const orvs_config_t *cfg, orvs_state_t *st, const orvs_frame_t *f,
                       const axis_t ax[2], const float snr[2])
{
    int i = (ax[0].usable && snr[0] >= cfg->min_snr) ? 0
            : ((ax[1].usable && snr[1] >= cfg->min_snr) ? 1 : -1);
    if (i < 0) {
        st->pll_valid = 0u;
        return;
    }
    uint64_t r = f->t0_us * 1000u + ax[i].est.t_ref_ns;
    float ph = ax[i].est.phase_rad;
    if (st->pll_valid && st->pll_axis == (uint8_t)i && st->pll_stage == ax[i].stage &&
        r > st->pll_t_ns && r - st->pll_t_ns < PLL_MAX_GAP_NS) {
        float dt = (float)(r - st->pll_t_ns) * 1e-9f;
        float pred = TWO_PI_F * st->freq_hz * dt;
        float dph = ph - st->pll_phase;
        float n = roundf((pred - dph) / TWO_PI_F);
        float fm = (dph + TWO_PI_F * n) / (TWO_PI_F * dt);
        float tol_hz = cfg->freq_tol * cfg->beacon_hz;
        float gate = tol_hz;
        if (st->pll_n > 0u) {
            /* phase noise of two frames' fundamental ~ sqrt(2)/SNR [rad] */
            float s = snr[i] > 0.0f ? 1.41421356f / snr[i] : 1e9f;
            gate = PLL_GATE_SIGMAS * s / (TWO_PI_F * dt);
            if (!(gate >= PLL_GATE_MIN_HZ))
                gate = PLL_GATE_MIN_HZ;
            if (gate > tol_hz)
                gate = tol_hz;
        }
        if (!(isfinite(fm) && fabsf(fm - st->freq_hz) < gate)) {
            if (st->pll_n > 0u && st->pll_miss > 0u && isfinite(fm) &&
                fabsf(fm - st->pll_fmiss) < gate + 0.25f * fabsf(fm - st->freq_hz) &&
                fabsf(fm - st->freq_hz) < tol_hz) {
                /* two alike (to a quarter of the step: the fit at the old
                 * frequency biases the phases): the beacon's frequency moved */
                st->freq_hz = fm;
                clamp_freq(cfg, st);
                st->pll_n = 1u;
                st->pll_miss = 0u;
                st->pll_t_ns = r;
                st->pll_phase = ph;
                return;
            }
            st->pll_fmiss = fm;
            if (st->pll_n == 0u || ++st->pll_miss >= PLL_MAX_MISSES) {
                /* the beacon changed (or the reference was bad): search again */
                st->pll_valid = 0u;
                st->pll_miss = 0u;
                return;
            }
            /* a phase jump: a new reference, the frequency kept */
            st->pll_t_ns = r;
            st->pll_phase = ph;
            return;
        }
        st->pll_miss = 0u;
        float gain = 1.0f / (float)(st->pll_n + 1u);
        if (gain < FREQ_ALPHA)
            gain = FREQ_ALPHA;
        else
            st->pll_n++;
        st->freq_hz += gain * (fm - st->freq_hz);
        clamp_freq(cfg, st);
    }
    if (!st->pll_valid) {
        st->pll_n = 0u;  /* a new lock: the gain schedule starts again */
        st->pll_miss = 0u;
    }
    st->pll_t_ns = r;
    st->pll_phase = ph;
    st->pll_axis = (uint8_t)i;
    st->pll_stage = ax[i].stage;
    st->pll_valid = 1u;
}

static void estimate(const orvs_config_t *cfg, const orvs_state_t *st, const orvs_frame_t *f,
                     const fs_frame_t *fs, axis_t *a)
{
    if (!a->has_pair)
        return;
    if (cfg->estimator == (uint8_t)ORVS_EST_RECTIFIED) {
        dm_rectified_fs(f, fs, a->ch[0], a->ch[1], cfg->sat_low, cfg->sat_high, &a->est);
        a->det_amp = dm_rectified_noise_fs(f, fs, a->ch[0], a->ch[1], st->freq_hz, &a->est);
    } else {
        dm_lockin_fs(f, fs, a->ch[0], a->ch[1], st->freq_hz, cfg->sat_low, cfg->sat_high,
                     &a->est);
    }
    float g = a->est_stage == 2u ? cfg->stage_gain_ratio : 1.0f;
    a->det_amp *= g;
    a->amp[0] = a->est.amp[0] * g;
    a->amp[1] = a->est.amp[1] * g;
    a->noise = a->est.noise_var * g * g;
    a->scale = (a->est.noise_scale > 0.0f && isfinite(a->est.noise_scale)) ? a->est.noise_scale
                                                                           : 1.0f;
}





int orvs_process_frame(const orvs_config_t *cfg, const orvs_caltable_t *table,
                       orvs_state_t *st, const orvs_frame_t *f, orvs_measurement_t *out)
{
    if (orvs_config_check(cfg) != ORVS_CFG_OK) {
        bad_config(st, cfg, f, out);
        st->out_seq++;
        st->frames++;
        st->bad_frames++;
        return 1;
    }
    uint32_t fst = 0u;  /* this frame's status */
    if (f->n > ORVS_MAX_SAMPLES)
        fst |= ORVS_ST_BAD_INPUT;
    uint16_t nv = f->n > ORVS_MAX_SAMPLES ? (uint16_t)ORVS_MAX_SAMPLES : f->n;
    for (uint16_t k = 0; k < nv; k++) {
        if (f->s[k].channel < 1u || f->s[k].channel > ORVS_NUM_CHANNELS) {
            fst |= ORVS_ST_BAD_INPUT;
            break;
        }
    }
    if (f->flags & ORVS_FRAME_OVERRUN)
        fst |= ORVS_ST_OVERRUN;

    /* the frame's per-channel statistics, one pass for all below (or the one
     * orvs_frame_acquired made of this very frame) */
    fs_frame_t fs_local;
    const fs_frame_t *fsp = &fs_local;
    uint16_t nv_scan = f->n > ORVS_MAX_SAMPLES ? (uint16_t)ORVS_MAX_SAMPLES : f->n;
    if (st->scan_valid && st->scan_seq == f->seq && st->scan_t0_us == f->t0_us &&
        st->scan.nv == nv_scan)
        fsp = &st->scan;
    else
        fs_scan(f, &fs_local);
    st->scan_valid = 0u;
    axis_t ax[2];
    choose_stage(cfg, st, fsp, 0u, &ax[0], &fst);
    choose_stage(cfg, st, fsp, 1u, &ax[1], &fst);
    /* A pipelined port has done this already, before starting the next frame;
     * it depends on the frame only, so doing it again changes nothing. */
    fs_plan_after(cfg, &st->plan, fsp);
    clamp_freq(cfg, st);
    for (int i = 0; i < 2; i++)
        estimate(cfg, st, f, fsp, &ax[i]);
    /* Not locked: search the frequency only if this frame shows a signal at the
     * frequency in use (at most 5 % off, a two-period fit loses < 2 % of the
     * amplitude, so detection does not need the search). Without a beacon in view
     * the frame then costs one fit per axis instead of a search (~6x). */
    if (cfg->estimator == (uint8_t)ORVS_EST_LOCKIN && !st->freq_locked) {
        float snr0[2] = {0.0f, 0.0f};
        for (int i = 0; i < 2; i++) {
            float nref = (st->noise_stage[i] == ax[i].stage && st->noise_var[i] > 0.0f)
                             ? st->noise_var[i] * ax[i].scale : ax[i].noise;
            if (ax[i].usable)
                snr0[i] = snr_of(ax[i].amp[0], ax[i].amp[1], nref);
        }
        /* Found: fit again at the found frequency (3 % off, the whole-period
         * window and the aliased harmonics leave ~1e-3 in Xm). Acquisition frames
         * are rare; one costs ~3 ordinary ones, inside the M4's frame budget. */
        if (snr0[0] >= cfg->min_snr || snr0[1] >= cfg->min_snr) {
            acquire_freq(cfg, st, f, ax, snr0);
            clamp_freq(cfg, st);
            for (int i = 0; i < 2; i++)
                estimate(cfg, st, f, fsp, &ax[i]);
        }
    }
    /* Smoothed: the noise along a unit template. The lock-in's amplitudes are in
     * fundamental units, and the template's fundamental share (scale) varies
     * from frame to frame where noise decides the harmonics' weights; each
     * frame's noise is the smoothed one in that frame's units (nsm). */
    float snr_frame[2] = {0.0f, 0.0f}, nsm[2] = {0.0f, 0.0f};
    for (int i = 0; i < 2; i++) {
        if (!ax[i].usable)
            continue;
        const float nu = ax[i].noise / ax[i].scale;
        if (st->noise_stage[i] != ax[i].stage || !(st->noise_var[i] > 0.0f) ||
            !isfinite(st->noise_var[i])) {
            st->noise_var[i] = nu;  /* first estimate, or a new stage's scale */
            st->noise_stage[i] = ax[i].stage;
            st->noise_n[i] = 1u;
        } else {
            float gain = 1.0f / (float)(st->noise_n[i] + 1u);
            if (gain < NOISE_ALPHA)
                gain = NOISE_ALPHA;
            if (st->noise_n[i] < 0xFFFFu)
                st->noise_n[i]++;  /* counts on: the threshold's dof (capped there) */
            st->noise_var[i] += gain * (nu - st->noise_var[i]);
        }
        if (!isfinite(st->noise_var[i]))
            st->noise_var[i] = 0.0f;
        nsm[i] = st->noise_var[i] * ax[i].scale;
        snr_frame[i] = snr_of(ax[i].amp[0], ax[i].amp[1], nsm[i]);
    }
    /* No signal on either axis: search the whole tolerance again next time. */
    if (cfg->estimator == (uint8_t)ORVS_EST_LOCKIN) {
        pll_update(cfg, st, f, ax, snr_frame);
        st->freq_locked = st->pll_valid;
    }

    /* Frame centre and skew from the pairs the estimates came from. */
    float cx = ax[0].est.t_centre_ns, cy = ax[1].est.t_centre_ns;
    float centre_ns = 0.0f, skew_us = 0.0f;
    if (ax[0].has_pair && ax[1].has_pair) {
        centre_ns = 0.5f * (cx + cy);
        skew_us = (cy - cx) * 1e-3f;
    } else if (ax[0].has_pair) {
        centre_ns = cx;
    } else if (ax[1].has_pair) {
        centre_ns = cy;
    }
    if (!(centre_ns >= 0.0f && centre_ns < 4.3e9f))
        centre_ns = 0.0f;
    if (!isfinite(skew_us))
        skew_us = 0.0f;
    uint64_t t_frame = f->t0_us + (uint64_t)(centre_ns * 1e-3f + 0.5f);

    if (st->acc_n == 0u) {
        memset(st->acc_amp, 0, sizeof st->acc_amp);
        st->acc_w[0] = st->acc_w[1] = 0.0f;
        st->acc_noise[0] = st->acc_noise[1] = 0.0f;
        st->acc_det[0] = st->acc_det[1] = 0.0f;
        st->acc_stage[0] = st->acc_stage[1] = 0u;
        st->acc_status = 0u;
        st->acc_skew_us = st->acc_freq_hz = st->acc_dt_us = 0.0f;
        st->acc_samples = 0u;
        st->acc_t_us = t_frame;
    }
    st->acc_status |= fst & (ORVS_ST_BAD_INPUT | ORVS_ST_OVERRUN);
    for (int i = 0; i < 2; i++) {
        if (!ax[i].usable)
            continue;
        st->acc_amp[2 * i] += ax[i].amp[0];
        st->acc_amp[2 * i + 1] += ax[i].amp[1];
        st->acc_w[i] += 1.0f;
        st->acc_noise[i] += nsm[i];
        st->acc_det[i] += snr_of(ax[i].det_amp, 0.0f, nsm[i]);
        st->acc_stage[i] = ax[i].stage;
    }
    st->acc_dt_us += (float)(t_frame - st->acc_t_us);
    st->acc_skew_us += skew_us;
    st->acc_freq_hz += st->freq_hz;
    st->acc_samples += (uint32_t)ax[0].est.n[0] + ax[0].est.n[1] + ax[1].est.n[0] + ax[1].est.n[1];
    st->acc_n++;
    st->frames++;
    if (fst & (ORVS_ST_BAD_INPUT | ORVS_ST_OVERRUN))
        st->bad_frames++;
    if (st->acc_n < cfg->windows_averaged)
        return 0;

    /* Output: the average over the frames in which each axis was usable. */
    uint32_t status = st->acc_status;
    float n = (float)st->acc_n;
    memset(out, 0, sizeof *out);
    float amp[4], noise[2], xm[2], sig_xm[2], snr[2];
    uint8_t stage[2];
    for (int i = 0; i < 2; i++) {
        float w = st->acc_w[i];
        if (w > 0.0f) {
            amp[2 * i] = st->acc_amp[2 * i] / w;
            amp[2 * i + 1] = st->acc_amp[2 * i + 1] / w;
            noise[i] = st->acc_noise[i] / w / w;  /* variance of a mean of w frames */
            stage[i] = st->acc_stage[i];
        } else {
            /* Never usable: report this frame's (saturated) amplitudes, flagged. */
            amp[2 * i] = ax[i].amp[0];
            amp[2 * i + 1] = ax[i].amp[1];
            noise[i] = ax[i].noise;
            stage[i] = 0u;
            if (ax[i].has_pair)
                status |= i ? ORVS_ST_SAT_Y : ORVS_ST_SAT_X;
            else
                status |= i ? ORVS_ST_NO_SIGNAL_Y : ORVS_ST_NO_SIGNAL_X;
        }
        for (int c = 0; c < 2; c++)
            amp[2 * i + c] = finite_or(amp[2 * i + c], 0.0f, &status);
        noise[i] = finite_or(noise[i], 0.0f, &status);
        snr[i] = snr_of(amp[2 * i], amp[2 * i + 1], noise[i]);
        float thr = det_threshold(cfg, st->noise_n[i]);
        int weak = snr[i] < thr;
        /* rectified: its amplitude of pure noise is the noise's deviation, so its
         * own SNR cannot say "no signal"; the lock-in's (of a w-frame mean) can */
        if (cfg->estimator == (uint8_t)ORVS_EST_RECTIFIED && w > 0.0f &&
            st->acc_det[i] / sqrtf(w) < thr)
            weak = 1;
        if (!orvs_ratio(amp[2 * i], amp[2 * i + 1], &xm[i]) || weak)
            status |= i ? ORVS_ST_NO_SIGNAL_Y : ORVS_ST_NO_SIGNAL_X;
        sig_xm[i] = orvs_ratio_sigma(amp[2 * i], amp[2 * i + 1], noise[i]);
    }
    float ang_x, ang_y;
    ratio_angles(cfg, table, st->table_error, xm, &ang_x, &ang_y, &status);
    fill_axes(cfg, amp, xm, ang_x, ang_y, snr, sig_xm, out, &status);
    out->freq_hz = finite_or(st->acc_freq_hz / n, cfg->beacon_hz, &status);
    out->xy_skew_us = finite_or(st->acc_skew_us / n, 0.0f, &status);
    float dt = st->acc_dt_us / n;
    out->t_us = st->acc_t_us + ((dt >= 0.0f && dt < 1.8e19f) ? (uint64_t)(dt + 0.5f) : 0u);
    out->seq = st->out_seq++;
    out->n_samples = st->acc_samples > 0xFFFFu ? (uint16_t)0xFFFFu : (uint16_t)st->acc_samples;
    out->stage_x = (status & ORVS_ST_SAT_X) ? 0u : stage[0];
    out->stage_y = (status & ORVS_ST_SAT_Y) ? 0u : stage[1];
    out->estimator = cfg->estimator;
    out->plan = cfg->plan;
    out->windows = st->acc_n;
    out->status = status;
    st->acc_n = 0u;
    return 1;
}

void orvs_frame_acquired(const orvs_config_t *cfg, orvs_state_t *st, const orvs_frame_t *f)
{
    fs_scan(f, &st->scan);
    st->scan_seq = f->seq;
    st->scan_t0_us = f->t0_us;
    st->scan_valid = 1u;
    fs_plan_after(cfg, &st->plan, &st->scan);
}
