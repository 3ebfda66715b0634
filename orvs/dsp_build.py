"""Build the cffi binding of the firmware's C core: ``python -m orvs.dsp_build``.

API mode, out of line: the C compiler checks every declaration below against
the real headers in ``orvs_fw/core/include``, and the core's own sources are
compiled into ``orvs/_orvs_core*.so`` (with ``orvs_board.h`` generated from
``hardware/frontend.toml`` by the same script CMake runs). Python then runs the
exact firmware arithmetic (``orvs.dsp``). Built without sanitizers: an ASan
runtime cannot be loaded into a normal Python process; the C unit tests cover
the core under ASan/UBSan.

The sources are every ``orvs_fw/core/src/*.c`` (:func:`sources`; the CMake
list of ``orvs_core`` names the same files, ``tests/packaging`` checks it), so a
new core file needs no edit here. Two callers, one build: ``make`` (the file
target of the binding, with its real prerequisites) and ``pip install`` /
``pip wheel`` (``setup.py``'s build_ext, which passes its own destination and
temporary folder). Builds in a private temporary folder (``build/gen-py`` by
default) and moves the finished module into place with ``os.replace``, so
concurrent builds do not collide.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CORE = REPO / "orvs_fw" / "core"
BOARD_TOML = REPO / "hardware" / "frontend.toml"


def sources() -> list[Path]:
    """The core's C files: every ``orvs_fw/core/src/*.c``, sorted."""
    return sorted((CORE / "src").glob("*.c"))


CDEF = r"""
#define ORVS_NUM_CHANNELS ...
#define ORVS_MAX_SAMPLES ...
#define ORVS_MB_MAX ...
#define ORVS_SEG_MAX_CH ...
#define ORVS_FRAME_OVERRUN ...
#define ORVS_CAL_HEADER_SIZE ...
#define ORVS_CAL_VERSION ...
#define ORVS_CAL_MAX_N ...
#define ORVS_CAL_OK ...
#define ORVS_CAL_E_SIZE ...
#define ORVS_CAL_E_MAGIC ...
#define ORVS_CAL_E_VERSION ...
#define ORVS_CAL_E_GRID ...
#define ORVS_CAL_E_CRC ...
#define ORVS_CAL_E_FOV ...
#define ORVS_CAL_E_NODE ...
#define ORVS_ST_SAT_X ...
#define ORVS_ST_SAT_Y ...
#define ORVS_ST_NO_SIGNAL_X ...
#define ORVS_ST_NO_SIGNAL_Y ...
#define ORVS_ST_OUT_OF_RANGE ...
#define ORVS_ST_UNCALIBRATED ...
#define ORVS_ST_TABLE_CORRUPT ...
#define ORVS_ST_OVERRUN ...
#define ORVS_ST_BAD_INPUT ...
#define ORVS_ST_CLOCK_FALLBACK ...
#define ORVS_ST_SWITCHING ...
#define ORVS_ST_FREQ_UNLOCKED ...
#define ORVS_ST_INVALID_MASK ...
#define ORVS_EST_RECTIFIED ...
#define ORVS_EST_LOCKIN ...
#define ORVS_PLAN_THESIS ...
#define ORVS_PLAN_SIMULTANEOUS ...
#define ORVS_LT_RADIANS ...
#define ORVS_LT_TANGENT ...

typedef struct {
    uint8_t n;
    uint8_t id[4];
    float freq_hz[4];
    float tol;
    ...;
} orvs_beacon_table_t;

typedef struct {
    float beacon_hz;
    float freq_tol;
    float adc_rate_sps;
    uint16_t sat_low;
    uint16_t sat_high;
    float stage_gain_ratio;
    float focal_length_m;
    float detector_half_m;
    float fov_half_rad;
    float thesis_window_s;
    float sim_periods;
    float min_snr;
    uint8_t estimator;
    uint8_t plan;
    uint8_t windows_averaged;
    uint8_t _pad;
    orvs_beacon_table_t beacons;
} orvs_config_t;

typedef struct {
    uint32_t t_ns;
    uint16_t value;
    uint8_t channel;
    uint8_t _pad;
} orvs_sample_t;

typedef struct {
    uint64_t t0_us;
    uint32_t seq;
    uint16_t n;
    uint16_t flags;
    orvs_sample_t s[...];
} orvs_frame_t;

typedef struct {
    uint8_t nch;
    uint8_t ch[4];
    uint32_t period_ns;
    uint32_t n_conv;
    ...;
} orvs_segment_t;

typedef struct {
    uint8_t stage_x;
    uint8_t stage_y;
    uint8_t step;
    ...;
} orvs_plan_state_t;

typedef struct {
    float amp[2];
    float noise_var;
    float freq_hz;
    float t_centre_ns;
    uint16_t n[2];
    uint8_t saturated;
    float phase_rad;
    uint32_t t_ref_ns;
    float noise_scale;
    ...;
} orvs_pair_est_t;

typedef struct { ...; } fs_frame_t;
typedef struct {
    uint32_t rebuilds;
    ...;
} orvs_mb_fit_t;

typedef struct {
    uint16_t nx, ny;
    uint32_t table_id, sensor_id, crc;
    float fov_half_rad;
    ...;
} orvs_caltable_t;

typedef struct {
    uint64_t t_us;
    uint32_t seq;
    uint32_t status;
    float amp[4];
    float xm, ym;
    float angle_x, angle_y;
    float snr_x, snr_y;
    float sigma_x, sigma_y;
    float freq_hz;
    float xy_skew_us;
    uint16_t n_samples;
    uint8_t stage_x;
    uint8_t stage_y;
    uint8_t estimator;
    uint8_t plan;
    uint8_t windows;
    uint8_t beacon_id;
    ...;
} orvs_measurement_t;

typedef struct {
    float freq_hz;
    float fit_hz;
    float trk_info;
    uint8_t pll_n;
    ...;
} orvs_beacon_state_t;

typedef struct {
    orvs_beacon_state_t b[4];
    orvs_mb_fit_t fit;
    ...;
} orvs_beacons_state_t;

typedef struct {
    orvs_plan_state_t plan;
    float freq_hz;
    float noise_var[2];
    uint32_t frames;
    uint32_t out_seq;
    uint32_t bad_frames;
    int32_t table_error;
    uint8_t freq_locked;
    orvs_beacons_state_t mb;
    ...;
} orvs_state_t;

void orvs_config_default(orvs_config_t *cfg);
int orvs_config_check(const orvs_config_t *cfg);
float orvs_config_window_hz(const orvs_config_t *cfg);
float orvs_config_window_s(const orvs_config_t *cfg);
const char *orvs_config_field_name(int code);

void orvs_plan_init(orvs_plan_state_t *ps);
void orvs_plan_begin(const orvs_config_t *cfg, orvs_plan_state_t *ps, orvs_segment_t *seg);
int orvs_plan_next(const orvs_config_t *cfg, orvs_plan_state_t *ps, const orvs_frame_t *f,
                   orvs_segment_t *seg);
uint32_t orvs_plan_nominal_frame_ns(const orvs_config_t *cfg);

void orvs_demod_rectified(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b,
                          uint16_t sat_low, uint16_t sat_high, orvs_pair_est_t *out);
float orvs_demod_rectified_noise(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b,
                                 float freq_hz, orvs_pair_est_t *est);
void orvs_demod_lockin(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, float freq_hz,
                       uint16_t sat_low, uint16_t sat_high, orvs_pair_est_t *out);
float orvs_demod_track_freq(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b,
                            float f0_hz, float tol);
float orvs_demod_lockin_multi(const orvs_frame_t *f, uint8_t ch_a, uint8_t ch_b, int n_beacons,
                              const float freqs_hz[], uint16_t sat_low, uint16_t sat_high,
                              orvs_pair_est_t out[]);
void fs_scan(const orvs_frame_t *f, fs_frame_t *s);
float orvs_demod_lockin_multi_fit(const orvs_frame_t *f, const fs_frame_t *fs, uint8_t ch_a,
                                  uint8_t ch_b, int n_beacons, const float freqs_hz[],
                                  uint16_t sat_low, uint16_t sat_high, orvs_mb_fit_t *fit,
                                  orvs_pair_est_t out[]);

uint32_t orvs_crc32(const uint8_t *buf, size_t len);
int orvs_caltable_load(const uint8_t *buf, size_t len, const orvs_config_t *cfg,
                       orvs_caltable_t *t);
uint32_t orvs_caltable_lookup(const orvs_caltable_t *t, float xm, float ym,
                              float *angle_x, float *angle_y);

void orvs_state_init(const orvs_config_t *cfg, orvs_state_t *st);
int orvs_process_frame(const orvs_config_t *cfg, const orvs_caltable_t *table,
                       orvs_state_t *st, const orvs_frame_t *f, orvs_measurement_t *out);
int orvs_process_frame_beacons(const orvs_config_t *cfg, const orvs_caltable_t *table,
                               orvs_state_t *st, const orvs_frame_t *f,
                               orvs_measurement_t out[]);
float orvs_nominal_angle(const orvs_config_t *cfg, float ratio);
float orvs_ratio_sigma(float a1, float a2, float noise_var);
float orvs_angle_sigma(const orvs_config_t *cfg, float xm, float sigma_xm);

int orvs_py_append(orvs_frame_t *f, const orvs_segment_t *seg, uint32_t t_rel0,
                   const uint16_t *values, uint32_t n);
int orvs_py_frame_set(orvs_frame_t *f, uint64_t t0_us, uint32_t seq, uint16_t flags,
                      const uint8_t *ch, const uint16_t *val, const uint32_t *t, uint32_t n);
void orvs_py_frame_get(const orvs_frame_t *f, uint8_t *ch, uint16_t *val, uint32_t *t);
void orvs_los_mount_rpy_deg(float roll_deg, float pitch_deg, float yaw_deg, float r_bs[9]);
float orvs_los_pair_distance(float ax1, float ay1, float ax2, float ay2, float baseline_m);
int orvs_los_landing_target(const float r_bs[9], float angle_x, float angle_y, uint8_t mode,
                            float *lt_x, float *lt_y);
void orvs_py_landing_target_many(const float *r_bs, const float *ax, const float *ay, size_t n,
                                 uint8_t mode, float *lx, float *ly, int32_t *rc);
void orvs_py_lookup_many(const orvs_caltable_t *tab, const float *xm, const float *ym,
                         size_t n, float *ax, float *ay, uint32_t *st);
"""

# Binding glue only (copying arrays in and out in one call each); no DSP here.
GLUE = r"""
#include "orvs/config.h"
#include "orvs/frame.h"
#include "orvs/plan.h"
#include "orvs/demod.h"
#include "orvs/multi.h"
#include "orvs/caltable.h"
#include "orvs/measure.h"
#include "orvs/ratio.h"
#include "orvs/status.h"
#include "orvs/los.h"

/* One executed segment: conversion k at t_rel0 + k * period_ns, channels
 * round-robin. Returns the samples appended (the frame never overflows). */
static int orvs_py_append(orvs_frame_t *f, const orvs_segment_t *seg, uint32_t t_rel0,
                          const uint16_t *values, uint32_t n)
{
    uint32_t k = 0;
    uint8_t nch = seg->nch ? seg->nch : 1u;
    for (; k < n && f->n < ORVS_MAX_SAMPLES; k++) {
        orvs_sample_t *s = &f->s[f->n++];
        s->t_ns = t_rel0 + k * seg->period_ns;
        s->value = values[k];
        s->channel = seg->ch[k % nch];
        s->_pad = 0;
    }
    return (int)k;
}

static int orvs_py_frame_set(orvs_frame_t *f, uint64_t t0_us, uint32_t seq, uint16_t flags,
                             const uint8_t *ch, const uint16_t *val, const uint32_t *t, uint32_t n)
{
    if (n > ORVS_MAX_SAMPLES)
        return -1;
    f->t0_us = t0_us;
    f->seq = seq;
    f->flags = flags;
    f->n = (uint16_t)n;
    for (uint32_t k = 0; k < n; k++) {
        f->s[k].t_ns = t[k];
        f->s[k].value = val[k];
        f->s[k].channel = ch[k];
        f->s[k]._pad = 0;
    }
    return 0;
}

static void orvs_py_frame_get(const orvs_frame_t *f, uint8_t *ch, uint16_t *val, uint32_t *t)
{
    uint16_t n = f->n > ORVS_MAX_SAMPLES ? (uint16_t)ORVS_MAX_SAMPLES : f->n;
    for (uint16_t k = 0; k < n; k++) {
        ch[k] = f->s[k].channel;
        val[k] = f->s[k].value;
        t[k] = f->s[k].t_ns;
    }
}

static void orvs_py_landing_target_many(const float *r_bs, const float *ax, const float *ay,
                                        size_t n, uint8_t mode, float *lx, float *ly, int32_t *rc)
{
    for (size_t k = 0; k < n; k++) {
        rc[k] = orvs_los_landing_target(r_bs, ax[k], ay[k], mode, &lx[k], &ly[k]);
    }
}

static void orvs_py_lookup_many(const orvs_caltable_t *tab, const float *xm, const float *ym,
                                size_t n, float *ax, float *ay, uint32_t *st)
{
    for (size_t k = 0; k < n; k++) {
        ax[k] = 0.0f;
        ay[k] = 0.0f;
        st[k] = orvs_caltable_lookup(tab, xm[k], ym[k], &ax[k], &ay[k]);
    }
}
"""


def _gen_board_header(out: Path) -> None:
    script = CORE / "gen_board_header.py"
    subprocess.run([sys.executable, str(script), str(BOARD_TOML), str(out)], check=True)


def build(dest: Path | None = None, *, tmp_root: Path | None = None, verbose: bool = False) -> Path:
    """Compile the binding into ``dest`` (default ``orvs/_orvs_core<EXT_SUFFIX>`` of
    the checkout) using a temporary folder under ``tmp_root`` (default
    ``build/gen-py``); returns the module's path."""
    from cffi import FFI

    if not sources():
        raise SystemExit(
            f"{CORE / 'src'}: no core sources; orvs.dsp_build builds from a source checkout "
            "(an installed orvs already has its binding)"
        )
    base = Path(tmp_root) if tmp_root is not None else REPO / "build" / "gen-py"
    base.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="cffi-", dir=base))
    try:
        gen = tmp / "gen"
        _gen_board_header(gen / "orvs_board.h")
        ffi = FFI()
        ffi.cdef(CDEF)
        ffi.set_source(
            "orvs._orvs_core",
            GLUE,
            sources=[str(s) for s in sources()],
            include_dirs=[str(CORE / "include"), str(gen)],
            extra_compile_args=["-std=c11", "-O2", "-Wall", "-Wdouble-promotion"],
            libraries=["m"],
        )
        so = Path(ffi.compile(tmpdir=str(tmp), verbose=verbose))
        dest = Path(dest) if dest is not None else REPO / "orvs" / so.name
        dest.parent.mkdir(parents=True, exist_ok=True)
        staged = dest.with_name(f".{so.name}.{os.getpid()}.tmp")
        shutil.copy2(so, staged)
        os.replace(staged, dest)
        return dest
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    dest = build(verbose=args.verbose)
    print(f"built {dest.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
