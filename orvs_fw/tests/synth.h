/* synth.h: synthetic ADC sample windows for the unit tests. A scene is the
 * beacon as each channel sees it: a band-passed square wave (odd harmonics with
 * the front end's roll-off, fundamental amplitude amp[ch] counts, peak) around
 * an offset, plus Gaussian noise, clipped to 16 bits. synth_frame drives an
 * acquisition plan exactly as a port does (begin, segments, next). */
#ifndef ORVS_TEST_SYNTH_H
#define ORVS_TEST_SYNTH_H

#include <stdint.h>
#include "orvs/config.h"
#include "orvs/frame.h"
#include "orvs/plan.h"

typedef struct {
    double amp[9];      /* fundamental amplitude per channel 1..8 [counts] */
    double offset[9];   /* mid level per channel [counts] */
    double freq_hz;
    double phase_rad;   /* beacon phase at t = 0 (absolute time) */
    double noise;       /* Gaussian sigma per sample [counts] */
    int harmonics;      /* 0: pure sine; else odd harmonics up to 15 */
    uint64_t rng;
} synth_scene_t;

void synth_scene_init(synth_scene_t *sc, double a_x1, double a_x2, double a_y1, double a_y2);
double synth_value(synth_scene_t *sc, int ch, double t_s);
double synth_gauss(synth_scene_t *sc);
/* Acquire one frame starting at t0_ns (absolute) following the plan; returns the
 * absolute end time [ns]. */
uint64_t synth_frame(const orvs_config_t *cfg, orvs_plan_state_t *ps, synth_scene_t *sc,
                     uint64_t t0_ns, orvs_frame_t *f);

#endif
