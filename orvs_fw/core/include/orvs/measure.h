/* From a frame to a measurement: amplitudes, stage selection, ratio, SNR,
 * calibrated angles and status. Pure arithmetic over the frame; all state that
 * carries across frames (tracked beacon frequency, noise estimate, stage choice
 * of the next frame, averaging) is in orvs_state_t, passed by pointer. */
#ifndef ORVS_MEASURE_H
#define ORVS_MEASURE_H

#include <stdint.h>
#include "orvs/config.h"
#include "orvs/frame.h"
#include "orvs/plan.h"
#include "orvs/framescan.h"
#include "orvs/caltable.h"
#include "orvs/status.h"
#include "orvs/multi.h"

typedef struct {
    uint64_t t_us;         /* time of the measurement: centre of its samples, us since boot */
    uint32_t seq;          /* output sequence number */
    uint32_t status;       /* orvs_status_bit */
    float amp[4];          /* A1x, A2x, A1y, A2y [stage-3-equivalent ADC counts] */
    float xm, ym;          /* raw ratios (A1 - A2) / (A1 + A2), in [-1, 1] */
    float angle_x, angle_y;/* [rad], sensor frame, atan2(ux, uz) / atan2(uy, uz) */
    float snr_x, snr_y;    /* amplitude SNR of each pair's sum [linear] */
    float sigma_x, sigma_y;/* 1-sigma of angle_x / angle_y from the SNR [rad] */
    float freq_hz;         /* beacon frequency used (tracked by lockin) */
    float xy_skew_us;      /* centre of the Y samples minus centre of the X samples [us] */
    uint16_t n_samples;    /* samples used */
    uint8_t stage_x;       /* 3, 2, or 0 when saturated */
    uint8_t stage_y;
    uint8_t estimator;     /* orvs_estimator_t used */
    uint8_t plan;          /* orvs_plan_kind_t used */
    uint8_t windows;       /* frames combined */
    uint8_t beacon_id;     /* the beacon table's id (cfg->beacons.id[]); 0 in single-beacon mode */
} orvs_measurement_t;

/* One configured beacon's state across frames (several-beacon mode). */
typedef struct {
    float freq_hz;          /* tracked frequency [Hz], within the table's nominal x (1 +/- tol) */
    float noise_var[2];     /* smoothed noise per axis along a unit template (as orvs_state_t's) */
    uint16_t noise_n[2];    /* frames in noise_var (threshold dof) */
    uint8_t noise_stage[2]; /* stage noise_var belongs to (0 = none yet) */
    uint8_t pll_valid;      /* frequency tracked (phase reference held) */
    uint8_t pll_n;          /* phase updates since the lock (gain schedule) */
    uint8_t pll_axis;       /* axis and stage of the reference phase */
    uint8_t pll_stage;
    uint64_t pll_t_ns;      /* time of the reference phase [ns, absolute] */
    float pll_phase;        /* fundamental phase of the pair sum there [rad] */
    /* averaging over cfg->windows_averaged frames */
    float acc_amp[4];
    float acc_w[2];
    float acc_noise[2];
    float acc_freq_hz;
    uint32_t acc_status;
    uint8_t acc_stage[2];
    uint8_t _pad[2];
    /* added after the first API: */
    float fit_hz;           /* the frequency the joint fit uses: follows freq_hz in steps
                               (the cached factorisation is rebuilt on a step) */
    float trk_info;         /* information of freq_hz [1/Hz^2]: 1/sqrt of it, its 1-sigma */
} orvs_beacon_state_t;

/* The several-beacon mode's state: one orvs_beacon_state_t per table entry (same
 * order as cfg->beacons), the switch test's smoothed level per axis (guard_*), and the table
 * it was set up for (a changed table resets it: no call needed after a parameter
 * change). */
typedef struct {
    orvs_beacon_state_t b[ORVS_MB_MAX];
    float guard_var[2];     /* smoothed switch-test statistic per axis [counts^2, of its stage] */
    uint16_t guard_n[2];    /* frames in guard_var */
    uint8_t guard_stage[2];
    uint8_t acc_n;          /* frames in the current average */
    uint8_t _pad[3];
    uint32_t acc_status;    /* frame-level bits (BAD_INPUT, OVERRUN) of the average */
    uint64_t acc_t_us;
    float acc_dt_us, acc_skew_us;
    uint32_t acc_samples;
    orvs_beacon_table_t table; /* the table b[] belongs to */
    /* added after the first API: */
    orvs_mb_fit_t fit;      /* the joint fit's factorisation, shared by both axes */
    orvs_config_t checked;  /* the last config orvs_config_check passed (compared byte
                               for byte: a changed field is checked again) */
    uint8_t checked_valid;
    uint8_t _pad2[7];
} orvs_beacons_state_t;

typedef struct {
    orvs_plan_state_t plan;
    float freq_hz;          /* tracked beacon frequency */
    float noise_var[2];     /* smoothed noise variance per axis (counts^2), along a unit
                               template (x the frame's noise_scale: of amp0 + amp1) */
    uint32_t frames;        /* frames processed */
    uint32_t out_seq;       /* next output sequence number */
    uint32_t bad_frames;    /* frames with BAD_INPUT or OVERRUN */
    /* averaging accumulator over cfg->windows_averaged frames */
    float acc_amp[4];
    float acc_w[2];
    uint64_t acc_t_us;      /* centre of the first frame of the current average */
    uint32_t acc_status;
    uint8_t acc_n;
    uint8_t _pad[3];
    /* Fields added after the first API (keep the ones above in place): */
    int32_t table_error;    /* set by the caller: last orvs_caltable_load result of a table
                               offered (0 = none offered or OK); nonzero with table == NULL
                               makes process_frame report TABLE_CORRUPT */
    uint8_t noise_stage[2]; /* stage the smoothed noise_var belongs to (0 = none yet) */
    uint8_t freq_locked;    /* lock-in has a tracked frequency (narrow search) */
    uint8_t acc_stage[2];   /* stage of the last usable frame per axis */
    uint8_t _pad2[3];
    float acc_noise[2];     /* sum of per-frame noise_var of the usable frames */
    float acc_skew_us;
    float acc_freq_hz;
    float acc_dt_us;        /* sum of frame centres minus acc_t_us (the first one's) */
    float acc_det[2];       /* rectified: sum of the per-frame lock-in detection SNR */
    /* lock-in frequency tracking by the phase advance between frames (a PLL): */
    uint64_t pll_t_ns;      /* absolute time of the last reference phase [ns] */
    float pll_phase;        /* fundamental phase of the pair sum there [rad] */
    uint8_t pll_axis;       /* axis (0 X, 1 Y) and stage it came from: phases of */
    uint8_t pll_stage;      /* different pairs/stages are not comparable */
    uint8_t pll_valid;
    uint8_t pll_n;          /* phase updates since acquisition (loop gain schedule) */
    uint32_t acc_samples;
    uint16_t noise_n[2];    /* frames in the smoothed noise_var (gain schedule, threshold dof) */
    uint8_t pll_miss;       /* consecutive phase updates outside the gate (phase jumps) */
    uint8_t _pad3[3];
    float pll_fmiss;        /* the frequency the last gated update measured [Hz] */
    /* orvs_frame_acquired's scan of the frame orvs_process_frame gets next */
    uint8_t scan_valid;
    uint8_t _pad4[3];
    uint32_t scan_seq;
    uint64_t scan_t0_us;
    fs_frame_t scan;
    /* several beacons (orvs_process_frame_beacons; cfg->beacons.n > 0): */
    orvs_beacons_state_t mb;
} orvs_state_t;

void orvs_state_init(const orvs_config_t *cfg, orvs_state_t *st);

/* Process one frame (the single-beacon mode: cfg->beacon_hz; it ignores
 * cfg->beacons). table may be NULL (uncalibrated). Returns 1 when *out holds
 * a new measurement (every cfg->windows_averaged frames), 0 otherwise. Updates
 * st->plan so the next frame samples the right stages. Never writes NaN/Inf. */
/* A frame is complete (a pipelined port, before it starts the next frame's
 * acquisition): the next frame's stages decided from it (orvs_plan_after_frame),
 * and its scan kept for orvs_process_frame, which then need not scan it again. */
void orvs_frame_acquired(const orvs_config_t *cfg, orvs_state_t *st, const orvs_frame_t *f);

int orvs_process_frame(const orvs_config_t *cfg, const orvs_caltable_t *table,
                       orvs_state_t *st, const orvs_frame_t *f, orvs_measurement_t *out);

/* Several beacons (cfg->beacons.n > 0; core/README.md "Several beacons"): one
 * frame, all configured beacons fitted jointly on each axis's chosen stage
 * (stage selection sees the sum of the beacons). Returns the number k of
 * measurements written to out[0..k): 0 while averaging (every
 * cfg->windows_averaged frames k = cfg->beacons.n, out[b] for table entry b, in
 * table order), each with its beacon_id, its own status (NO_SIGNAL_X/Y from its
 * own SNR, SWITCHING when a window's switch test refused it (a beacon switched on
 * or off inside it: that window is left out of every beacon's average on that
 * axis), FREQ_UNLOCKED, SAT_X/Y and the frame-level bits shared), amplitudes,
 * angles, sigma, SNR and tracked freq_hz; seq increments per measurement. The
 * frame the plan acquires with a table is orvs_config_window_s's (an even
 * number of the lowest beacon's periods, >= 96 samples per channel). With cfg->beacons.n == 0 it is
 * orvs_process_frame (k = 0 or 1, out[0] bit-identical, beacon_id 0). A bad
 * config gives one BAD_INPUT measurement (k = 1), as orvs_process_frame. out
 * must hold ORVS_MB_MAX measurements. Never writes NaN/Inf. */
int orvs_process_frame_beacons(const orvs_config_t *cfg, const orvs_caltable_t *table,
                               orvs_state_t *st, const orvs_frame_t *f,
                               orvs_measurement_t out[ORVS_MB_MAX]);

/* Nominal lens model, used when uncalibrated: tan(angle) = xm * L/2 / f. */
float orvs_nominal_angle(const orvs_config_t *cfg, float ratio);

#endif
