/* QEMU build: the ADC source replays windows linked into flash. The plan's
 * segments are executed exactly as on the board, taking the next recorded samples
 * (values and true times) instead of converting; a segment whose channel order
 * differs from the recording, a recording that ends early or a frame the plan
 * ends before the recording does is flagged ORVS_FRAME_OVERRUN, never hidden. */
#include "adc.h"
#include "replay.h"
#include "timebase.h"

typedef struct {
    uint32_t frame;     /* next replay frame */
    uint32_t end;       /* one past the selected set's last frame */
    uint32_t pos;       /* next sample within the current frame */
    const orvs_replay_frame_t *cur;
    uint8_t pending;    /* a segment was replayed and waits for its acquisition time */
    uint64_t due_us;    /* ... which ends here (emulated time) */
    uint32_t seg_us;    /* acquisition time per segment forced by the test hook, 0 = as recorded */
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

uint32_t orvs_adc_period_ns(uint32_t period_ns)
{
    return period_ns; /* the replayed windows carry their own sample times */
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

void orvs_replay_set_segment_us(uint32_t us)
{
    g_r.seg_us = us;
}

/* The segment's samples at once; it is reported complete only when the time the
 * board would spend converting it has passed, so processing overlaps as on the
 * board (and an iteration that is too slow overruns as it would there). */
void orvs_adc_start(const orvs_segment_t *seg, orvs_frame_t *f)
{
    uint64_t dur_us = g_r.seg_us ? g_r.seg_us : ((uint64_t)seg->n_conv * seg->period_ns) / 1000u;
    g_r.due_us = orvs_time_us() + dur_us;
    g_r.pending = 1u;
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

int orvs_adc_take_complete(uint32_t *at_cycles)
{
    if (!g_r.pending || orvs_time_us() < g_r.due_us) return 0;
    g_r.pending = 0u;
    *at_cycles = (uint32_t)(g_r.due_us * orvs_cycles_per_us());   /* as orvs_cycles() counts here */
    return 1;
}

int orvs_adc_busy(void)
{
    return 0;
}

void orvs_adc_abort(orvs_frame_t *f)
{
    (void)f;
}

void orvs_adc_frame_end(orvs_frame_t *f)
{
    if (g_r.cur && g_r.pos != g_r.cur->n) f->flags |= ORVS_FRAME_OVERRUN;
}

void orvs_adc_stats(orvs_adc_stats_t *out)
{
    *out = g_r.st;
}
