/* Run-time configuration of the measurement core. Defaults come from
 * hardware/frontend.toml through the generated orvs_board.h, so the board file
 * stays the one source of every hardware number (defaults are not restated here:
 * `grep ORVS_BOARD_ build/host/gen/orvs_board.h` prints them). */
#ifndef ORVS_CONFIG_H
#define ORVS_CONFIG_H

#include <stdint.h>

/* Beacons fitted jointly at most (several-beacon mode, multi.h; README "Several beacons"). */
#define ORVS_MB_MAX 4

/* The configured beacons (issue 14; core/README.md "Several beacons").
 * n = 0: the single-beacon mode (cfg->beacon_hz, measurements carry beacon id 0;
 *   the other fields are then ignored and not checked).
 * n = 1..ORVS_MB_MAX: orvs_process_frame_beacons fits these beacons jointly and
 *   reports one measurement per beacon with its id. Entries 0..n-1 are used, in
 *   any order (the loop does not need them sorted): id[b] unique and nonzero;
 *   freq_hz[b] its nominal frequency, 200 .. 10000 Hz, below 0.4 x the
 *   per-channel sample rate of the simultaneous plan, and no two within 10 % of
 *   each other (the fit's resolution is about half the lowest frequency). The
 *   crosstalk figures need the sampling-locked plan, freq = fs_ch / M with M
 *   from hardware/frontend.toml [beacon_plans] (divisors 48, 24 or 48, 24, 12, 6);
 *   other frequencies run but leak (README). tol: each beacon's clock tolerance,
 *   fraction (1e-6 .. 0.01; a crystal is 1e-4): its tracked frequency stays within
 *   freq_hz[b] x (1 +/- tol). The frame then spans an even number of periods of
 *   the lowest table frequency (the switch test halves the window), at least
 *   cfg->sim_periods and at least ORVS_MB_WIN_MIN samples per channel (the
 *   fit's fixed cost per frame spread over ~4 ms: every locked plan gets the
 *   same 96-sample window, 2 periods of fs_ch / 48), with the table's tol as the
 *   margin (orvs_config_window_s; cfg->beacon_hz and freq_tol are not used).
 *   Requires the simultaneous plan and the lock-in estimator. */
typedef struct {
    uint8_t n;
    uint8_t id[ORVS_MB_MAX];
    uint8_t _pad[3];
    float freq_hz[ORVS_MB_MAX];
    float tol;
} orvs_beacon_table_t;

typedef enum { ORVS_EST_RECTIFIED = 0, ORVS_EST_LOCKIN = 1, ORVS_EST_COUNT } orvs_estimator_t;
typedef enum { ORVS_PLAN_THESIS = 0, ORVS_PLAN_SIMULTANEOUS = 1, ORVS_PLAN_COUNT } orvs_plan_kind_t;

typedef struct {
    float beacon_hz;          /* nominal beacon modulation frequency [Hz] */
    float freq_tol;           /* lock-in search range, fraction of beacon_hz (>= 0.03) */
    float adc_rate_sps;       /* conversions per second on the SPI bus, all channels */
    uint16_t sat_low;         /* a sample < sat_low saturates its pair [counts] */
    uint16_t sat_high;        /* a sample > sat_high saturates its pair [counts] */
    float stage_gain_ratio;   /* stage-3 / stage-2 gain at beacon_hz: stage-2 amplitudes are
                                 reported in stage-3-equivalent counts. Default
                                 ORVS_BOARD_STAGE_GAIN_RATIO, derived from [stage3] by
                                 gen_board_header.py (not a typed number) */
    float focal_length_m;     /* lens focal length [m] (nominal model) */
    float detector_half_m;    /* half the PSD's active width L/2 [m] */
    float fov_half_rad;       /* half field of view [rad] */
    float thesis_window_s;    /* thesis plan: one pair's window [s] */
    float sim_periods;        /* simultaneous plan: window length in beacon periods */
    float min_snr;            /* amplitude SNR below which an axis has NO_SIGNAL */
    uint8_t estimator;        /* orvs_estimator_t */
    uint8_t plan;             /* orvs_plan_kind_t */
    uint8_t windows_averaged; /* frames combined per output measurement (>= 1) */
    uint8_t _pad;
    orvs_beacon_table_t beacons; /* several beacons (n = 0: off, the single-beacon mode) */
} orvs_config_t;

/* Board defaults (from the generated orvs_board.h); beacons.n = 0, beacons.tol the
 * board's beacon clock tolerance. */
void orvs_config_default(orvs_config_t *cfg);

/* The frequency whose periods size the simultaneous plan's frame [Hz]:
 * cfg->beacon_hz, or with a beacon table (beacons.n > 0) its lowest frequency. */
float orvs_config_window_hz(const orvs_config_t *cfg);

/* Several beacons: the joint fit's window holds at least this many samples per
 * channel (config.h, beacons). */
#define ORVS_MB_WIN_MIN 96

/* The simultaneous plan's frame duration [s]: sim_periods periods of beacon_hz
 * at -freq_tol, or with a beacon table the several-beacon frame above. */
float orvs_config_window_s(const orvs_config_t *cfg);

/* 0 if every field is in range, else a negative code naming the first bad field
 * (ORVS_CFG_E_*); the core refuses to run on a bad config. */
int orvs_config_check(const orvs_config_t *cfg);

/* orvs_config_check results: the first field out of range. */
enum {
    ORVS_CFG_OK = 0,
    ORVS_CFG_E_BEACON_HZ = -1,        /* 200 .. 10000 Hz */
    ORVS_CFG_E_FREQ_TOL = -2,         /* 0.03 .. 0.25 */
    ORVS_CFG_E_ADC_RATE_SPS = -3,     /* 1e3 .. 1e6 */
    ORVS_CFG_E_SAT_LOW = -4,          /* sat_low < sat_high */
    ORVS_CFG_E_SAT_HIGH = -5,
    ORVS_CFG_E_STAGE_GAIN_RATIO = -6, /* 1 .. 1000 */
    ORVS_CFG_E_FOCAL_LENGTH_M = -7,   /* 1 mm .. 1 m */
    ORVS_CFG_E_DETECTOR_HALF_M = -8,  /* 0.1 mm .. 0.1 m */
    ORVS_CFG_E_FOV_HALF_RAD = -9,     /* 0 .. 1.2 rad */
    ORVS_CFG_E_THESIS_WINDOW_S = -10, /* >= 1 beacon period, 4 windows fit ORVS_MAX_SAMPLES */
    ORVS_CFG_E_SIM_PERIODS = -11,     /* 1 .. 16, window fits ORVS_MAX_SAMPLES */
    ORVS_CFG_E_MIN_SNR = -12,         /* 0 .. 1e6 */
    ORVS_CFG_E_ESTIMATOR = -13,
    ORVS_CFG_E_PLAN = -14,
    ORVS_CFG_E_WINDOWS_AVERAGED = -15, /* 1 .. 255 */
    /* the beacon table (checked only when beacons.n > 0): */
    ORVS_CFG_E_BEACONS_N = -16,       /* n <= ORVS_MB_MAX */
    ORVS_CFG_E_BEACONS_ID = -17,      /* ids nonzero and unique */
    ORVS_CFG_E_BEACONS_FREQ = -18,    /* 200 .. 10000 Hz, < 0.4 fs_ch, >= 10 % apart, frame and
                                         the fit's window (ORVS_MB_WIN_MAX) fit */
    ORVS_CFG_E_BEACONS_TOL = -19,     /* 1e-6 .. 0.01 */
    ORVS_CFG_E_BEACONS_MODE = -20     /* needs plan simultaneous and estimator lockin */
};

/* Name of the orvs_config_t field an ORVS_CFG_E_* code refers to ("" for OK,
 * "?" for an unknown code): for error messages on the host and in Python. */
const char *orvs_config_field_name(int code);

#endif
