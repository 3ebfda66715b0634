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

#endif
