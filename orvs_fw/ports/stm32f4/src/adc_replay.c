/* QEMU build: the ADC source replays windows linked into flash. The plan's
 * segments are executed exactly as on the board, taking the next recorded samples
 * (values and true times) instead of converting; a segment whose channel order
 * differs from the recording, a recording that ends early or a frame the plan
 * ends before the recording does is flagged ORVS_FRAME_OVERRUN, never hidden. */
#include "adc.h"
#include "replay.h"

typedef struct {
    uint32_t frame;     /* next replay frame */
    uint32_t end;       /* one past the selected set's last frame */
    uint32_t pos;       /* next sample within the current frame */
    const orvs_replay_frame_t *cur;
    orvs_adc_stats_t st;
} orvs_replay_t;

static orvs_replay_t g_r;

int orvs_replay_select(uint32_t k)
{
    if (k >= orvs_replay_nsets) {
        g_r.frame = g_r.end = 0;
        return -1;
    }
    g_r.frame = orvs_replay_sets[k].first_frame;
    g_r.end = g_r.frame + orvs_replay_sets[k].nframes;
    return (int)orvs_replay_sets[k].plan;
}

void orvs_adc_init(const orvs_clock_t *clk)
{
    (void)clk;
    g_r.cur = 0;
    g_r.st.replay = 1;
}

int orvs_adc_frame_begin(orvs_frame_t *f)
{
    if (g_r.frame >= g_r.end) return 0;
    g_r.cur = &orvs_replay_frames[g_r.frame++];
    g_r.pos = 0;
    f->t0_us = g_r.cur->t0_us;
    f->seq = g_r.cur->seq;
    f->n = 0;
    f->flags = g_r.cur->flags;
    return 1;
}

void orvs_adc_acquire(const orvs_segment_t *seg, orvs_frame_t *f)
{
    if (seg->nch == 0 || seg->nch > ORVS_SEG_MAX_CH) {
        f->flags |= ORVS_FRAME_OVERRUN;
        return;
    }
    for (uint32_t k = 0; k < seg->n_conv; k++) {
        if (g_r.pos >= g_r.cur->n || f->n >= ORVS_MAX_SAMPLES) {
            f->flags |= ORVS_FRAME_OVERRUN;
            g_r.st.late++;
            return;
        }
        const orvs_sample_t *s = &orvs_replay_samples[g_r.cur->first + g_r.pos++];
        if (s->channel != seg->ch[k % seg->nch]) f->flags |= ORVS_FRAME_OVERRUN;
        f->s[f->n++] = *s;
        g_r.st.conversions++;
    }
}

void orvs_adc_frame_end(orvs_frame_t *f)
{
    if (g_r.cur && g_r.pos != g_r.cur->n) f->flags |= ORVS_FRAME_OVERRUN;
}

void orvs_adc_stats(orvs_adc_stats_t *out)
{
    *out = g_r.st;
}
