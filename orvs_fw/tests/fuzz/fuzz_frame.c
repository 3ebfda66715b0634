/* fuzz_frame: libFuzzer target for orvs_process_frame on arbitrary bytes.
 * Byte 0 picks estimator, plan and averaging; byte 1 the mode:
 *   even: raw frames, 8 bytes per sample (t_ns u32, value u16, channel u8, pad),
 *         any channel, any time, any count (n may claim more than the buffer);
 *   odd:  frames acquired through the real plan, the input supplying the values.
 * Up to 6 frames go through one state; every output field must be finite and
 * the ratios in [-1, 1] whatever the bytes. Each frame also goes through the
 * several-beacon joint fit (multi.h) with 1..4 beacons (byte 0's top bits) on
 * the sampling-locked plan: its estimates and guard must be finite; and through
 * the several-beacon loop (orvs_process_frame_beacons) with a table of those
 * beacons on its own state: at most one measurement per beacon, each finite,
 * with a table id, in table order. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "orvs/measure.h"
#include "orvs/multi.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check(const orvs_measurement_t *m)
{
    const float v[] = {m->amp[0], m->amp[1], m->amp[2], m->amp[3], m->xm, m->ym,
                       m->angle_x, m->angle_y, m->snr_x, m->snr_y, m->sigma_x, m->sigma_y,
                       m->freq_hz, m->xy_skew_us};
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++)
        if (!isfinite(v[i]))
            abort();
    if (!(m->xm >= -1.0f && m->xm <= 1.0f && m->ym >= -1.0f && m->ym <= 1.0f))
        abort();
    if (m->stage_x > 3u || m->stage_y > 3u)
        abort();
}

/* The joint fit on the X pair at fs_ch / {48, 24, 12, 6} of the 94 ksps plan. */
static void check_multi(const orvs_frame_t *f, unsigned nb)
{
    const float fs = 1e9f / (4.0f * 10638.0f);
    const float freqs[ORVS_MB_MAX] = {fs / 48.0f, fs / 24.0f, fs / 12.0f, fs / 6.0f};
    orvs_pair_est_t e[ORVS_MB_MAX];
    float g = orvs_demod_lockin_multi(f, 1u, 2u, (int)nb, freqs, 2u, 65533u, e);
    if (!isfinite(g) || g < 0.0f)
        abort();
    for (unsigned b = 0; b < nb; b++)
        if (!isfinite(e[b].amp[0]) || !isfinite(e[b].amp[1]) || !isfinite(e[b].noise_var) ||
            !isfinite(e[b].phase_rad))
            abort();
}

static orvs_frame_t frame;  /* 8 KB: off the fuzzer's stack */
static orvs_state_t st_mb;  /* the several-beacon loop's state (its fit cache: ~7 KB) */

static void check_beacons_loop(const orvs_config_t *cfg, const orvs_frame_t *f, unsigned nb)
{
    orvs_measurement_t out[ORVS_MB_MAX];
    int k = orvs_process_frame_beacons(cfg, NULL, &st_mb, f, out);
    if (k < 0 || k > (int)nb)
        abort();
    for (int b = 0; b < k; b++) {
        check(&out[b]);
        if (k == (int)nb && out[b].beacon_id != cfg->beacons.id[b])
            abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 2u)
        return 0;
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    cfg.estimator = (uint8_t)(data[0] & 1u);
    cfg.plan = (uint8_t)((data[0] >> 1) & 1u);
    cfg.windows_averaged = (uint8_t)(1u + ((data[0] >> 2) & 3u));
    int planned = data[1] & 1u;
    data += 2;
    size -= 2;
    orvs_state_t st;
    orvs_state_init(&cfg, &st);
    const unsigned nb = 1u + ((data[-2] >> 4) & 3u);
    orvs_config_t cfg_mb;
    orvs_config_default(&cfg_mb);
    cfg_mb.windows_averaged = cfg.windows_averaged;
    cfg_mb.beacons.n = (uint8_t)nb;
    for (unsigned b = 0; b < nb; b++) {
        static const float div[ORVS_MB_MAX] = {48.0f, 24.0f, 12.0f, 6.0f};
        cfg_mb.beacons.id[b] = (uint8_t)(10u + b);
        cfg_mb.beacons.freq_hz[b] = 1e9f / (4.0f * 10638.0f) / div[b];
    }
    orvs_state_init(&cfg_mb, &st_mb);
    orvs_measurement_t m;
    size_t pos = 0;
    for (int fr = 0; fr < 6 && pos < size; fr++) {
        memset(&frame, 0, sizeof frame);
        frame.t0_us = 1000u * (uint64_t)fr;
        if (planned) {
            orvs_segment_t seg;
            orvs_plan_begin(&cfg, &st.plan, &seg);
            uint32_t t = 0;
            do {
                for (uint32_t k = 0; k < seg.n_conv && frame.n < ORVS_MAX_SAMPLES; k++) {
                    orvs_sample_t *s = &frame.s[frame.n++];
                    s->channel = seg.ch[k % seg.nch];
                    s->t_ns = t + k * seg.period_ns;
                    uint16_t v = 32768u;
                    if (pos + 2u <= size) {
                        v = (uint16_t)(data[pos] | (data[pos + 1] << 8));
                        pos += 2;
                    }
                    s->value = v;
                }
                t += seg.n_conv * seg.period_ns;
            } while (orvs_plan_next(&cfg, &st.plan, &frame, &seg));
        } else {
            uint16_t n = 0;
            if (pos + 2u <= size) {
                n = (uint16_t)(data[pos] | (data[pos + 1] << 8));
                pos += 2;
            }
            uint16_t k = 0;
            for (; k < n && k < ORVS_MAX_SAMPLES && pos + 8u <= size; k++, pos += 8) {
                orvs_sample_t *s = &frame.s[k];
                memcpy(&s->t_ns, data + pos, 4);
                s->value = (uint16_t)(data[pos + 4] | (data[pos + 5] << 8));
                s->channel = data[pos + 6];
                frame.flags = data[pos + 7] == 0xFFu ? ORVS_FRAME_OVERRUN : frame.flags;
            }
            /* n as the bytes claim, even past what was filled (the core clamps) */
            frame.n = n > k && n <= ORVS_MAX_SAMPLES ? k : n;
        }
        if (orvs_process_frame(&cfg, NULL, &st, &frame, &m))
            check(&m);
        check_multi(&frame, 1 + ((data[-2] >> 4) & 3u));
        check_beacons_loop(&cfg_mb, &frame, nb);
    }
    return 0;
}
