/* What the single-beacon loop (measure.c) and the several-beacon loop
 * (measure_beacons.c) share: the per-axis stage choice, the detection
 * threshold, SNR, the finiteness guard, the bad-config measurement, the
 * calibrated angles and the output's per-axis fields. Private
 * to the core; static inline so each loop compiles them as its own (measure.c's
 * code is what it was before the split: the firmware-rate budget). */
#ifndef ORVS_MEASURE_PRIV_H
#define ORVS_MEASURE_PRIV_H

#include <math.h>
#include <string.h>

#include "orvs/measure.h"
#include "orvs/demod.h"
#include "orvs/ratio.h"
#include "orvs/stage.h"
#include "orvs/framescan.h"
#include "fmath.h"

#define SNR_MAX 1e9f

typedef struct {
    uint8_t stage;       /* 3, 2, or 0 */
    uint8_t has_pair;    /* est holds an estimate (usable pair, maybe saturated) */
    uint8_t usable;      /* unsaturated usable pair */
    uint8_t est_stage;   /* stage of the pair est came from */
    uint8_t ch[2];
    orvs_pair_est_t est;
    float amp[2];        /* stage-3-equivalent */
    float noise;         /* variance of amp[0] + amp[1], stage-3-equivalent */
    float scale;         /* noise / scale: along a unit template (comparable across frames) */
    float det_amp;       /* rectified: lock-in amplitude in its noise units (detection) */
} axis_t;

static inline void choose_stage(const orvs_config_t *cfg, orvs_state_t *st, const fs_frame_t *fs,
                         uint8_t axis, axis_t *a, uint32_t *status)
{
    orvs_pair_scan_t s3, s2;
    fs_pair_scan(fs, orvs_stage_channel(axis, 3u, 0u), orvs_stage_channel(axis, 3u, 1u),
                 cfg->sat_low, cfg->sat_high, &s3);
    fs_pair_scan(fs, orvs_stage_channel(axis, 2u, 0u), orvs_stage_channel(axis, 2u, 1u),
                 cfg->sat_low, cfg->sat_high, &s2);
    int u3 = orvs_stage_usable(&s3), u2 = orvs_stage_usable(&s2);
    memset(a, 0, sizeof *a);
    if (u3 && !s3.saturated) {
        a->stage = a->est_stage = 3u;
        a->usable = 1u;
    } else if (u2 && !s2.saturated) {
        a->stage = a->est_stage = 2u;
        a->usable = 1u;
    } else if (u3 || u2) {
        a->est_stage = u2 ? 2u : 3u;  /* saturated everywhere sampled */
        *status |= axis ? ORVS_ST_SAT_Y : ORVS_ST_SAT_X;
    } else {
        /* Nothing usable sampled for this axis: a malformed frame. */
        *status |= ORVS_ST_BAD_INPUT | (axis ? ORVS_ST_NO_SIGNAL_Y : ORVS_ST_NO_SIGNAL_X);
    }
    if (a->est_stage) {
        a->has_pair = 1u;
        a->ch[0] = orvs_stage_channel(axis, a->est_stage, 0u);
        a->ch[1] = orvs_stage_channel(axis, a->est_stage, 1u);
    }
    (void)st; /* the next frame's stages: orvs_plan_after_frame (plan.c) */
}

/* Detection threshold on the SNR for a noise estimate of nu dof. With the noise
 * known, noise alone passes min_snr with probability p = exp(-min_snr^2 / 2)
 * (the amplitude sum of noise is Rayleigh). With the noise estimated from nu
 * dof, SNR^2/2 is F(2, nu) distributed, P(F > x) = (1 + 2x/nu)^(-nu/2); the
 * threshold that keeps the same p is sqrt(nu (exp(min_snr^2 / nu) - 1)). That
 * matters after a reset (power-up, stage change: ~1 dof per frame), where the
 * plain threshold would pass noise alone 20 % of the time in the first frame.
 * Capped at 10 x min_snr so a beacon at SNR > 50 is valid from its first frame;
 * noise alone then still passes in ~2 % of resets (first frame; 1e-3 after). */
#define NOISE_DOF_MAX 63.0f  /* (2 - a)/a: the smoothing's dof at 1 per frame */

static inline float det_threshold(const orvs_config_t *cfg, uint16_t frames)
{
    float nu = (float)frames;
    if (nu > NOISE_DOF_MAX)
        nu = NOISE_DOF_MAX;
    float cap = 10.0f * cfg->min_snr;
    if (!(nu >= 1.0f))
        return cap;
    float q = cfg->min_snr * cfg->min_snr / nu;
    if (q > 60.0f)
        return cap;  /* expf would overflow; the cap is far below anyway */
    float thr = sqrtf(nu * (fm_expf(q) - 1.0f));
    return (isfinite(thr) && thr < cap) ? thr : cap;
}

static inline float finite_or(float x, float dflt, uint32_t *status)
{
    if (isfinite(x))
        return x;
    *status |= ORVS_ST_BAD_INPUT;
    return dflt;
}

static inline float snr_of(float a1, float a2, float noise)
{
    float s = a1 + a2;
    if (!(s > 0.0f) || !isfinite(s))
        return 0.0f;
    if (!(noise > 0.0f))
        return SNR_MAX;
    float r = s / sqrtf(noise);
    return (isfinite(r) && r < SNR_MAX) ? r : SNR_MAX;
}

static inline void bad_config(const orvs_state_t *st, const orvs_config_t *cfg, const orvs_frame_t *f,
                       orvs_measurement_t *out)
{
    memset(out, 0, sizeof *out);
    out->t_us = f->t0_us;
    out->seq = st->out_seq;
    out->status = ORVS_ST_BAD_INPUT | ORVS_ST_NO_SIGNAL_X | ORVS_ST_NO_SIGNAL_Y;
    out->sigma_x = out->sigma_y = ORVS_SIGMA_MAX;
    out->estimator = cfg->estimator;
    out->plan = cfg->plan;
    out->windows = 1u;
}

/* The angles of the ratios xm[0..1] [rad]: through the calibration table when
 * there is one (OUT_OF_RANGE: the nominal model's angles stay), else the nominal
 * lens model (UNCALIBRATED; TABLE_CORRUPT when a table was offered and refused). */
static inline void ratio_angles(const orvs_config_t *cfg, const orvs_caltable_t *table,
                                int32_t table_error, const float xm[2], float *ang_x,
                                float *ang_y, uint32_t *status)
{
    *ang_x = orvs_nominal_angle(cfg, xm[0]);
    *ang_y = orvs_nominal_angle(cfg, xm[1]);
    if (table != NULL) {
        float tx = *ang_x, ty = *ang_y;
        if (orvs_caltable_lookup(table, xm[0], xm[1], &tx, &ty) == 0u) {
            *ang_x = tx;
            *ang_y = ty;
        } else {
            *status |= ORVS_ST_OUT_OF_RANGE;
        }
    } else {
        *status |= ORVS_ST_UNCALIBRATED;
        if (table_error != 0)
            *status |= ORVS_ST_TABLE_CORRUPT;
    }
}

/* The output fields both loops fill alike (amplitudes, ratios, angles, SNR,
 * sigma), each guarded finite. */
static inline void fill_axes(const orvs_config_t *cfg, const float amp[4], const float xm[2],
                             float ang_x, float ang_y, const float snr[2], const float sig_xm[2],
                             orvs_measurement_t *out, uint32_t *status)
{
    for (int c = 0; c < 4; c++)
        out->amp[c] = amp[c];
    out->xm = finite_or(xm[0], 0.0f, status);
    out->ym = finite_or(xm[1], 0.0f, status);
    out->angle_x = finite_or(ang_x, 0.0f, status);
    out->angle_y = finite_or(ang_y, 0.0f, status);
    out->snr_x = finite_or(snr[0], 0.0f, status);
    out->snr_y = finite_or(snr[1], 0.0f, status);
    out->sigma_x = finite_or(orvs_angle_sigma(cfg, out->xm, sig_xm[0]), ORVS_SIGMA_MAX, status);
    out->sigma_y = finite_or(orvs_angle_sigma(cfg, out->ym, sig_xm[1]), ORVS_SIGMA_MAX, status);
}

#endif
