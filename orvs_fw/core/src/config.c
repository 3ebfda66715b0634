/* config.c: the run-time configuration. Defaults come from the generated
 * orvs_board.h (hardware/frontend.toml is the one source of hardware numbers);
 * the check refuses any field out of range, including combinations whose
 * windows would not fit a frame (ORVS_MAX_SAMPLES), so the rest of the core can
 * rely on a sane config. */
#include "orvs/config.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "orvs/frame.h"
#include "orvs/multi.h"
#include "orvs/plan.h"
#include "orvs_board.h"

void orvs_config_default(orvs_config_t *cfg)
{
    cfg->beacon_hz = ORVS_BOARD_BEACON_HZ;
    cfg->freq_tol = ORVS_BOARD_FREQ_TOL;
    cfg->adc_rate_sps = ORVS_BOARD_ADC_RATE_SPS;
    cfg->sat_low = (uint16_t)ORVS_BOARD_SAT_LOW;
    cfg->sat_high = (uint16_t)ORVS_BOARD_SAT_HIGH;
    cfg->stage_gain_ratio = ORVS_BOARD_STAGE_GAIN_RATIO;
    cfg->focal_length_m = ORVS_BOARD_FOCAL_LENGTH_M;
    cfg->detector_half_m = 0.5f * ORVS_BOARD_DETECTOR_WIDTH_M;
    cfg->fov_half_rad = ORVS_BOARD_FOV_HALF_RAD;
    cfg->thesis_window_s = ORVS_BOARD_THESIS_WINDOW_S;
    cfg->sim_periods = ORVS_BOARD_SIM_PERIODS;
    cfg->min_snr = ORVS_BOARD_MIN_SNR;
    cfg->estimator = (uint8_t)ORVS_EST_LOCKIN;
    cfg->plan = (uint8_t)ORVS_PLAN_SIMULTANEOUS;
    cfg->windows_averaged = 1u;
    cfg->_pad = 0u;
    memset(&cfg->beacons, 0, sizeof cfg->beacons);  /* n = 0: the single-beacon mode */
    cfg->beacons.tol = ORVS_BOARD_BEACON_TOL;
}

float orvs_config_window_hz(const orvs_config_t *cfg)
{
    float f = cfg->beacon_hz;
    if (cfg->beacons.n == 0u || cfg->beacons.n > ORVS_MB_MAX)
        return f;
    f = cfg->beacons.freq_hz[0];
    for (int i = 1; i < cfg->beacons.n; i++)
        if (cfg->beacons.freq_hz[i] < f)
            f = cfg->beacons.freq_hz[i];
    return f;
}

float orvs_config_window_s(const orvs_config_t *cfg)
{
    if (cfg->beacons.n == 0u || cfg->beacons.n > ORVS_MB_MAX)
        return cfg->sim_periods / (cfg->beacon_hz * (1.0f - cfg->freq_tol));
    /* several beacons: an even number of the lowest's periods, at least
     * sim_periods, and enough for ORVS_MB_WIN_MIN samples per channel; the
     * margin the table's tolerance (the frequencies are known), so the window
     * is exactly those periods */
    const float fmin = orvs_config_window_hz(cfg);
    const float per_samples = cfg->adc_rate_sps / 4.0f / fmin;
    int n = (int)cfg->sim_periods;
    if (n < 2)
        n = 2;
    n += n % 2;
    while ((float)n * per_samples < (float)ORVS_MB_WIN_MIN - 0.5f && n < 64)
        n += 2;
    return (float)n / (fmin * (1.0f - cfg->beacons.tol));
}

/* NaN fails every comparison, so "!(lo <= x && x <= hi)" also refuses NaN. */
static int in_range(float x, float lo, float hi) { return isfinite(x) && x >= lo && x <= hi; }

/* The beacon table (config.h): only when beacons.n > 0. The several-beacon
 * frame (orvs_config_window_s) must fit a frame and its window the joint fit's
 * buffer, and every beacon stay below 0.4 x the simultaneous plan's per-channel
 * rate (its fundamental must be fitted; multifit.c drops a beacon above). */
static int check_beacons(const orvs_config_t *cfg)
{
    const orvs_beacon_table_t *t = &cfg->beacons;
    if (t->n > ORVS_MB_MAX)
        return ORVS_CFG_E_BEACONS_N;
    if (cfg->plan != (uint8_t)ORVS_PLAN_SIMULTANEOUS || cfg->estimator != (uint8_t)ORVS_EST_LOCKIN)
        return ORVS_CFG_E_BEACONS_MODE;
    const float fs_ch = cfg->adc_rate_sps / 4.0f;
    float fmin = 0.0f;
    for (int i = 0; i < t->n; i++) {
        if (t->id[i] == 0u)
            return ORVS_CFG_E_BEACONS_ID;
        for (int j = 0; j < i; j++)
            if (t->id[j] == t->id[i])
                return ORVS_CFG_E_BEACONS_ID;
    }
    for (int i = 0; i < t->n; i++) {
        const float fi = t->freq_hz[i];
        if (!in_range(fi, 200.0f, 10000.0f) || !(fi < 0.4f * fs_ch))
            return ORVS_CFG_E_BEACONS_FREQ;
        for (int j = 0; j < i; j++) {
            const float hi = fi > t->freq_hz[j] ? fi : t->freq_hz[j];
            if (fabsf(fi - t->freq_hz[j]) < 0.1f * hi)
                return ORVS_CFG_E_BEACONS_FREQ;
        }
        if (fmin == 0.0f || fi < fmin)
            fmin = fi;
    }
    if (!in_range(t->tol, 1e-6f, 0.01f))
        return ORVS_CFG_E_BEACONS_TOL;
    const float win = orvs_config_window_s(cfg);
    if (win * cfg->adc_rate_sps + 4.0f > (float)ORVS_MAX_SAMPLES ||
        win * (1.0f - t->tol) * fs_ch > (float)ORVS_MB_WIN_MAX + 0.5f)
        return ORVS_CFG_E_BEACONS_FREQ;  /* the joint fit's window must fit its buffer */

    return ORVS_CFG_OK;
}


int orvs_config_check(const orvs_config_t *cfg)
{
    if (cfg == NULL)
        return ORVS_CFG_E_BEACON_HZ;
    if (!in_range(cfg->beacon_hz, 200.0f, 10000.0f))
        return ORVS_CFG_E_BEACON_HZ;
    if (!in_range(cfg->freq_tol, 0.03f, 0.25f))
        return ORVS_CFG_E_FREQ_TOL;
    if (!in_range(cfg->adc_rate_sps, 1e3f, 1e6f))
        return ORVS_CFG_E_ADC_RATE_SPS;
    if (cfg->sat_low >= cfg->sat_high)
        return ORVS_CFG_E_SAT_LOW;
    if ((unsigned)(cfg->sat_high - cfg->sat_low) < 16u)
        return ORVS_CFG_E_SAT_HIGH;
    if (!in_range(cfg->stage_gain_ratio, 1.0f, 1000.0f))
        return ORVS_CFG_E_STAGE_GAIN_RATIO;
    if (!in_range(cfg->focal_length_m, 1e-3f, 1.0f))
        return ORVS_CFG_E_FOCAL_LENGTH_M;
    if (!in_range(cfg->detector_half_m, 1e-4f, 0.1f))
        return ORVS_CFG_E_DETECTOR_HALF_M;
    if (!in_range(cfg->fov_half_rad, 1e-3f, 1.2f))
        return ORVS_CFG_E_FOV_HALF_RAD;
    /* A thesis window spans at least one beacon period and all four pair
     * windows (X3, X2, Y3, Y2) fit one frame. */
    if (!in_range(cfg->thesis_window_s, 1.0f / cfg->beacon_hz, 0.05f) ||
        4.0f * (cfg->thesis_window_s * cfg->adc_rate_sps + 2.0f) > (float)ORVS_MAX_SAMPLES)
        return ORVS_CFG_E_THESIS_WINDOW_S;
    if (!in_range(cfg->sim_periods, 1.0f, 16.0f) ||
        cfg->sim_periods / (cfg->beacon_hz * (1.0f - cfg->freq_tol)) * cfg->adc_rate_sps +
                4.0f > (float)ORVS_MAX_SAMPLES)
        return ORVS_CFG_E_SIM_PERIODS;
    if (!in_range(cfg->min_snr, 0.0f, 1e6f))
        return ORVS_CFG_E_MIN_SNR;
    if (cfg->estimator >= (uint8_t)ORVS_EST_COUNT)
        return ORVS_CFG_E_ESTIMATOR;
    if (cfg->plan >= (uint8_t)ORVS_PLAN_COUNT)
        return ORVS_CFG_E_PLAN;
    if (cfg->windows_averaged < 1u)
        return ORVS_CFG_E_WINDOWS_AVERAGED;
    if (cfg->beacons.n != 0u)
        return check_beacons(cfg);
    return ORVS_CFG_OK;
}

const char *orvs_config_field_name(int code)
{
    switch (code) {
    case ORVS_CFG_OK: return "";
    case ORVS_CFG_E_BEACON_HZ: return "beacon_hz";
    case ORVS_CFG_E_FREQ_TOL: return "freq_tol";
    case ORVS_CFG_E_ADC_RATE_SPS: return "adc_rate_sps";
    case ORVS_CFG_E_SAT_LOW: return "sat_low";
    case ORVS_CFG_E_SAT_HIGH: return "sat_high";
    case ORVS_CFG_E_STAGE_GAIN_RATIO: return "stage_gain_ratio";
    case ORVS_CFG_E_FOCAL_LENGTH_M: return "focal_length_m";
    case ORVS_CFG_E_DETECTOR_HALF_M: return "detector_half_m";
    case ORVS_CFG_E_FOV_HALF_RAD: return "fov_half_rad";
    case ORVS_CFG_E_THESIS_WINDOW_S: return "thesis_window_s";
    case ORVS_CFG_E_SIM_PERIODS: return "sim_periods";
    case ORVS_CFG_E_MIN_SNR: return "min_snr";
    case ORVS_CFG_E_ESTIMATOR: return "estimator";
    case ORVS_CFG_E_PLAN: return "plan";
    case ORVS_CFG_E_WINDOWS_AVERAGED: return "windows_averaged";
    case ORVS_CFG_E_BEACONS_N: return "beacons.n";
    case ORVS_CFG_E_BEACONS_ID: return "beacons.id";
    case ORVS_CFG_E_BEACONS_FREQ: return "beacons.freq_hz";
    case ORVS_CFG_E_BEACONS_TOL: return "beacons.tol";
    case ORVS_CFG_E_BEACONS_MODE: return "beacons (plan/estimator)";
    default: return "?";
    }
}
