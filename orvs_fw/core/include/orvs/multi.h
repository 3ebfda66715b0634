/* Several beacons separated by frequency division: the harmonic bases of all
 * configured beacons in one least-squares fit per channel of a pair, so each
 * beacon's amplitude is estimated with the others projected out. Design, the
 * frequency plan and the noise model: orvs_fw/core/README.md, "Several beacons". */
#ifndef ORVS_MULTI_H
#define ORVS_MULTI_H

#include <stdint.h>
#include "orvs/demod.h"
#include "orvs/frame.h"
#include "orvs/config.h"  /* ORVS_MB_MAX */
#include "orvs/framescan.h"

/* Joint lock-in of n_beacons (1..ORVS_MB_MAX) beacons at freqs_hz[] over all the
 * pair's samples (the whole window, each sample at its true time): per channel
 * an offset plus, for every beacon, the odd harmonics 1, 3, 5 usable at its
 * frequency (below 0.4 x the per-channel rate). Per beacon b, out[b] as
 * orvs_demod_lockin: amplitudes of both channels projected on the pair sum's
 * coefficients of that beacon [counts, fundamental units], noise_var of
 * amp[0] + amp[1] from the channel difference orthogonal to the sum, through the
 * joint fit's covariance (so a near neighbour's correlation inflates it as it
 * should), phase, samples used, saturation. Beacons whose frequency is not
 * finite or <= 0 get a cleared estimate.
 * Returns the guard power: the largest power of a guard line (odd multiples of
 * half the lowest frequency, fitted with the beacons when the window holds an
 * even number of its periods) in the pair sum, scaled so that in a stationary
 * window its mean is the per-sample noise variance of one channel [counts^2]
 * (chi2(2)/2 times it); a beacon switching within the window raises it. 0 when no
 * guard fits. Callers divide by their smoothed noise and refuse the window's
 * measurements above min_snr^2. */
float orvs_demod_lockin_multi(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, int n_beacons,
                              const float freqs_hz[], uint16_t sat_low, uint16_t sat_high,
                              orvs_pair_est_t out[]);

/* The joint fit's window-basis factorisation, kept across frames by the
 * measurement loop (orvs_beacons_state_t): for a uniformly strided pair (the
 * simultaneous plan) the normal matrix depends only on the fit frequencies, the
 * window length m and the sample step, so it is factored once, with each
 * beacon's block of its inverse (the coefficient covariance) and the Goertzel
 * constants of every harmonic line, and reused while those stay the same
 * (README "Several beacons", cost). Opaque to callers: zero it to start. */
#define ORVS_MB_BASES (ORVS_MB_MAX + 1)          /* the beacons and the guard comb */
#define ORVS_MB_NH 3                             /* odd harmonics 1, 3, 5 (harmfit.h) */
#define ORVS_MB_NP (1 + 2 * ORVS_MB_NH * ORVS_MB_BASES)
#define ORVS_MB_TRI ((ORVS_MB_NP * (ORVS_MB_NP + 1)) / 2)
/* Samples per channel window at most on the cached path (its two channels'
 * samples are buffered on the stack): two periods of 420 Hz and up at the
 * simultaneous plan's 23.5 kHz per channel (orvs_config_check refuses a beacon
 * table whose window would be longer). */
#define ORVS_MB_WIN_MAX 112
typedef struct {
    uint8_t valid, ok, nb, np;
    uint8_t nh[ORVS_MB_BASES], off[ORVS_MB_BASES];
    uint16_t m;
    uint32_t step_ns;
    float omega[ORVS_MB_BASES];                  /* rad/s of each basis entry */
    float L[ORVS_MB_TRI];                        /* the Cholesky factor, then its inverse */
    float Minv[ORVS_MB_NP * ORVS_MB_NP];         /* its inverse, full (row-major) */
    float W[ORVS_MB_BASES][2 * ORVS_MB_NH][2 * ORVS_MB_NH]; /* 2 M^-1 blocks: the pair sum's covariance */
    float g_lam[ORVS_MB_BASES][ORVS_MB_NH];      /* Goertzel (Reinsch) per line */
    float g_c[ORVS_MB_BASES][ORVS_MB_NH], g_s[ORVS_MB_BASES][ORVS_MB_NH];
    float g_er[ORVS_MB_BASES][ORVS_MB_NH], g_ei[ORVS_MB_BASES][ORVS_MB_NH];
    float g_hr[ORVS_MB_BASES], g_hi[ORVS_MB_BASES]; /* the fundamental's half-window closing */
    uint8_t g_form[ORVS_MB_BASES][ORVS_MB_NH];   /* 1: cos h w step > 0, 2: otherwise */
    uint8_t rot_valid[2];                        /* per channel of a pair: its rotation to t_ref */
    uint8_t _pad[3];
    int64_t rot_t0[2];
    float rot_c[2][ORVS_MB_NP], rot_s[2][ORVS_MB_NP];
    uint32_t rebuilds;                           /* factorisations made (a cost counter) */
} orvs_mb_fit_t;

/* The measurement loop's joint fit: orvs_demod_lockin_multi's estimates on a
 * frame already scanned (fs: its scan, fs_scan; NULL fits nothing and returns
 * -1), through the cached factorisation *fit (not NULL; rebuilt when the
 * beacons' frequencies, the window or the step changed), up to float rounding
 * (the right-hand side by Goertzel's recurrence, the normal matrix in closed
 * form). Without the guard comb: the switch test takes its place, and it is
 * what this returns: max over the beacons of their fundamental's whole-window
 * sum against twice its first half's, (|D_a|^2 + |D_b|^2) / (2 m) [counts^2],
 * in a steady window one channel's per-sample noise variance times chi2(4)/4
 * (every beacon has whole periods in each half when the window holds an even
 * number of the lowest's periods; else 0: no test), and about a beacon's
 * squared amplitude x m/8 when it switches on or off inside the window (README
 * "Identity": unlike the guard comb, it sees every beacon, the far ones too).
 * Only for a pair whose two channels are uniformly sampled at one step with
 * windows of equal length <= ORVS_MB_WIN_MAX samples (the simultaneous plan's
 * frames): otherwise it fits nothing and returns -1 (out[] cleared). */
float orvs_demod_lockin_multi_fit(const orvs_frame_t *f, const fs_frame_t *fs, uint8_t ch_a,
                                  uint8_t ch_b, int n_beacons, const float freqs_hz[],
                                  uint16_t sat_low, uint16_t sat_high, orvs_mb_fit_t *fit,
                                  orvs_pair_est_t out[]);

#endif
