/* Incremental reader of the .orvw sample-window stream (format in window_reader.h). */
#include "window_reader.h"

#include <stdio.h>
#include <string.h>

enum { ST_FILE_HDR, ST_HDR_EXTRA, ST_FRAME_HDR, ST_RECORDS, ST_SKIP, ST_SCAN, ST_FATAL };

static uint16_t rd16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t rd32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static uint64_t rd64(const uint8_t *p) { return (uint64_t)rd32(p) | ((uint64_t)rd32(p + 4) << 32); }

static void report(const orvs_wr_sink_t *s, orvs_wr_error_t code, uint64_t off, const char *what)
{
    if (s != NULL && s->on_error != NULL) {
        s->on_error(s->ctx, code, off, what);
    }
}

void orvs_wr_init(orvs_wr_t *r)
{
    memset(r, 0, sizeof *r);
    r->state = ST_FILE_HDR;
    r->plan = ORVS_WIN_PLAN_UNSET;
}

static void fatal(orvs_wr_t *r, const orvs_wr_sink_t *s, orvs_wr_error_t code, uint64_t off,
                  const char *what)
{
    report(s, code, off, what);
    r->fatal = 1;
    r->state = ST_FATAL;
}

static void file_header(orvs_wr_t *r, const orvs_wr_sink_t *s)
{
    char msg[96];
    if (memcmp(r->buf, ORVS_WIN_MAGIC, 4) != 0) {
        fatal(r, s, ORVS_WR_E_MAGIC, 0, "expected magic \"ORVW\" (not an ORVS window stream)");
        return;
    }
    uint16_t version = rd16(r->buf + 4), hsize = rd16(r->buf + 6);
    if (version != ORVS_WIN_VERSION) {
        snprintf(msg, sizeof msg, "expected version %u, got %u", ORVS_WIN_VERSION, version);
        fatal(r, s, ORVS_WR_E_VERSION, 4, msg);
        return;
    }
    if (hsize < ORVS_WIN_HEADER_SIZE || hsize > ORVS_WIN_HEADER_MAX) {
        snprintf(msg, sizeof msg, "expected header_size %u..%u, got %u", ORVS_WIN_HEADER_SIZE,
                 ORVS_WIN_HEADER_MAX, hsize);
        fatal(r, s, ORVS_WR_E_HEADER, 6, msg);
        return;
    }
    r->plan = r->buf[8];
    r->header_done = 1;
    r->skip = hsize - ORVS_WIN_HEADER_SIZE;
    r->have = 0;
    r->state = r->skip ? ST_HDR_EXTRA : ST_FRAME_HDR;
}

static void frame_header(orvs_wr_t *r, const orvs_wr_sink_t *s)
{
    uint16_t n = rd16(r->buf + 18);
    r->frame.t0_us = rd64(r->buf + 4);
    r->frame.seq = rd32(r->buf + 12);
    r->frame.flags = rd16(r->buf + 16);
    r->frame.n = n;
    r->have = 0;
    r->rec = 0;
    r->bad_channel = 0;
    if (n > ORVS_MAX_SAMPLES) {
        char msg[96];
        snprintf(msg, sizeof msg, "frame seq %u: n = %u exceeds ORVS_MAX_SAMPLES (%u); skipped",
                 (unsigned)r->frame.seq, n, (unsigned)ORVS_MAX_SAMPLES);
        report(s, ORVS_WR_E_OVERSIZE, r->frame_off + 18u, msg);
        r->frames_bad++;
        r->skip = (uint32_t)n * ORVS_WIN_RECORD;
        r->state = ST_SKIP;
        return;
    }
    r->state = ST_RECORDS;
}

static void frame_done(orvs_wr_t *r, const orvs_wr_sink_t *s)
{
    if (r->bad_channel) {
        r->frames_bad++;
    } else {
        r->frames_ok++;
        if (s != NULL && s->on_frame != NULL) {
            s->on_frame(s->ctx, &r->frame);
        }
    }
    r->state = ST_FRAME_HDR;
    r->have = 0;
}

static void record(orvs_wr_t *r, const orvs_wr_sink_t *s)
{
    orvs_sample_t *smp = &r->frame.s[r->rec];
    smp->t_ns = rd32(r->buf);
    smp->value = rd16(r->buf + 4);
    smp->channel = r->buf[6];
    smp->_pad = 0;
    if ((smp->channel < 1u || smp->channel > ORVS_NUM_CHANNELS) && !r->bad_channel) {
        char msg[96];
        snprintf(msg, sizeof msg, "frame seq %u sample %u: channel %u, expected 1..%u; frame dropped",
                 (unsigned)r->frame.seq, (unsigned)r->rec, smp->channel, ORVS_NUM_CHANNELS);
        report(s, ORVS_WR_E_CHANNEL, r->offset - ORVS_WIN_RECORD + 6u, msg); /* the channel byte */
        r->bad_channel = 1;
    }
    r->rec++;
    r->have = 0;
}

/* A byte where a frame marker byte was expected: resynchronise on the next marker. */
static void lost_sync(orvs_wr_t *r, const orvs_wr_sink_t *s, uint8_t c)
{
    report(s, ORVS_WR_E_MARKER, r->frame_off,
           "expected frame marker \"ORVF\"; skipping to the next marker");
    r->frames_bad++;
    r->state = ST_SCAN;
    r->scan_match = (c == (uint8_t)ORVS_WIN_MARKER[0]) ? 1u : 0u;
    r->frame_off = r->offset - r->scan_match; /* offset of a possible marker start */
}

int orvs_wr_feed(orvs_wr_t *r, const uint8_t *buf, size_t len, const orvs_wr_sink_t *sink)
{
    for (size_t k = 0; k < len; k++) {
        uint8_t c = buf[k];
        r->offset++;
        switch (r->state) {
        case ST_FATAL: return -1;
        case ST_FILE_HDR:
            r->buf[r->have++] = c;
            if (r->have == ORVS_WIN_HEADER_SIZE) {
                file_header(r, sink);
            }
            break;
        case ST_HDR_EXTRA:
        case ST_SKIP:
            if (--r->skip == 0u) {
                r->state = ST_FRAME_HDR;
                r->have = 0;
            }
            break;
        case ST_FRAME_HDR:
            if (r->have == 0u) {
                r->frame_off = r->offset - 1u;
            }
            /* "ORVF" has no proper prefix that is also a suffix, so on a mismatch the
             * scan restarts at this byte */
            if (r->have < 4u && c != (uint8_t)ORVS_WIN_MARKER[r->have]) {
                lost_sync(r, sink, c);
                break;
            }
            r->buf[r->have++] = c;
            if (r->have == ORVS_WIN_FRAME_HEADER) {
                frame_header(r, sink);
                if (r->state == ST_RECORDS && r->frame.n == 0u) {
                    frame_done(r, sink);
                }
            }
            break;
        case ST_RECORDS:
            r->buf[r->have++] = c;
            if (r->have == ORVS_WIN_RECORD) {
                record(r, sink);
                if (r->rec == r->frame.n) {
                    frame_done(r, sink);
                }
            }
            break;
        case ST_SCAN:
            if (c == (uint8_t)ORVS_WIN_MARKER[r->scan_match]) {
                r->scan_match++;
            } else {
                r->scan_match = (c == (uint8_t)ORVS_WIN_MARKER[0]) ? 1u : 0u;
            }
            if (r->scan_match == 4u) {
                memcpy(r->buf, ORVS_WIN_MARKER, 4);
                r->have = 4;
                r->frame_off = r->offset - 4u;
                r->state = ST_FRAME_HDR;
            }
            break;
        default: return -1;
        }
    }
    return r->fatal ? -1 : 0;
}

int orvs_wr_finish(orvs_wr_t *r, const orvs_wr_sink_t *sink)
{
    char msg[112];
    switch (r->state) {
    case ST_FATAL: return -1;
    case ST_FILE_HDR:
    case ST_HDR_EXTRA:
        snprintf(msg, sizeof msg, "stream ended inside the %u-byte file header",
                 ORVS_WIN_HEADER_SIZE);
        report(sink, ORVS_WR_E_TRUNCATED, r->offset, msg);
        return -1;
    case ST_FRAME_HDR:
        if (r->have == 0u) {
            return 0;
        }
        snprintf(msg, sizeof msg, "stream ended inside a frame header (%u of %u bytes)",
                 (unsigned)r->have, ORVS_WIN_FRAME_HEADER);
        break;
    case ST_RECORDS:
        snprintf(msg, sizeof msg, "frame seq %u truncated: %u of %u samples",
                 (unsigned)r->frame.seq, (unsigned)r->rec, (unsigned)r->frame.n);
        break;
    case ST_SKIP:
        snprintf(msg, sizeof msg, "stream ended inside a skipped frame");
        report(sink, ORVS_WR_E_TRUNCATED, r->frame_off, msg);
        return -1; /* already counted as bad when skipped */
    case ST_SCAN:
        snprintf(msg, sizeof msg, "stream ended while looking for a frame marker");
        report(sink, ORVS_WR_E_TRUNCATED, r->offset, msg);
        return -1;
    default: return -1;
    }
    report(sink, ORVS_WR_E_TRUNCATED, r->frame_off, msg);
    r->frames_bad++;
    return -1;
}
