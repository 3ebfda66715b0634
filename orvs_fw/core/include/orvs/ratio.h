/* Ratio Xm = (A1 - A2) / (A1 + A2), the nominal lens model and the 1-sigma of
 * both from the amplitude noise. */
#ifndef ORVS_RATIO_H
#define ORVS_RATIO_H

#include "orvs/config.h"

/* Ratio clamped to [-1, 1]; 0 and a return of 0 when A1 + A2 <= 0 (no signal). */
int orvs_ratio(float a1, float a2, float *xm);

/* 1-sigma of Xm from the variance of A1 + A2 (noise_var; per channel sigma_A^2 =
 * noise_var / 2): var(Xm) = 4 sigma_A^2 (A1^2 + A2^2) / (A1 + A2)^4. Returns
 * ORVS_SIGMA_MAX when the sum is not positive. */
float orvs_ratio_sigma(float a1, float a2, float noise_var);

/* 1-sigma of the angle: sigma_xm times d angle / d Xm of the nominal model
 * tan(angle) = Xm L/2 / f, capped at ORVS_SIGMA_MAX. */
float orvs_angle_sigma(const orvs_config_t *cfg, float xm, float sigma_xm);

#define ORVS_SIGMA_MAX 3.14159265f  /* "unknown": larger than any angle */

#endif
