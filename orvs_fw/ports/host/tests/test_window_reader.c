/* ctest: the .orvw reader on hand-built streams, fed whole and one byte at a time
 * (the same frames and the same error offsets either way). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "window_reader.h"

static int g_fail;
#define CHECK(c)                                                              \
    do {                                                                      \
        if (!(c)) {                                                           \
            fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #c); \
            g_fail = 1;                                                       \
        }                                                                     \
    } while (0)

typedef struct {
    unsigned frames, errors;
    uint32_t seqs[16];
    uint16_t ns[16];
    orvs_wr_error_t codes[16];
    uint64_t offsets[16];
} log_t;

static void on_frame(void *c, const orvs_frame_t *f)
{
    log_t *l = c;
    if (l->frames < 16u) {
        l->seqs[l->frames] = f->seq;
        l->ns[l->frames] = f->n;
    }
    l->frames++;
}

static void on_error(void *c, orvs_wr_error_t code, uint64_t off, const char *what)
{
    log_t *l = c;
    (void)what;
    if (l->errors < 16u) {
        l->codes[l->errors] = code;
        l->offsets[l->errors] = off;
    }
    l->errors++;
}

static size_t put(uint8_t *b, size_t at, const void *p, size_t n)
{
    memcpy(b + at, p, n);
    return at + n;
}

static size_t header(uint8_t *b, uint8_t plan)
{
    uint8_t h[16] = {'O', 'R', 'V', 'W', 1, 0, 16, 0, plan, 0, 0, 0, 0, 0, 0, 0};
    return put(b, 0, h, sizeof h);
}

static size_t frame(uint8_t *b, size_t at, uint32_t seq, uint16_t n, uint8_t bad_ch_at)
{
    uint8_t h[20] = {'O', 'R', 'V', 'F'};
    uint64_t t0 = 1000u + seq;
    memcpy(h + 4, &t0, 8); /* the host is little-endian, as the format */
    memcpy(h + 12, &seq, 4);
    memcpy(h + 18, &n, 2);
    at = put(b, at, h, sizeof h);
    for (uint16_t i = 0; i < n && i < 2000u; i++) {
        uint8_t r[8] = {0};
        uint32_t t = i * 10638u;
        memcpy(r, &t, 4);
        r[4] = 0x00, r[5] = 0x80;
        r[6] = (uint8_t)((i == bad_ch_at) ? 9u : (uint8_t)(1u + i % 4u));
        at = put(b, at, r, sizeof r);
    }
    return at;
}

static void run(const uint8_t *b, size_t len, int bytewise, log_t *l, int *rc_feed, int *rc_end)
{
    static orvs_wr_t r;
    memset(l, 0, sizeof *l);
    orvs_wr_sink_t s = {.on_frame = on_frame, .on_error = on_error, .ctx = l};
    orvs_wr_init(&r);
    *rc_feed = 0;
    if (bytewise) {
        for (size_t i = 0; i < len; i++) {
            *rc_feed |= orvs_wr_feed(&r, b + i, 1, &s);
        }
    } else {
        *rc_feed = orvs_wr_feed(&r, b, len, &s);
    }
    *rc_end = orvs_wr_finish(&r, &s);
}

static void both(const uint8_t *b, size_t len, log_t *l, int *rc_feed, int *rc_end)
{
    log_t a;
    int fa, ea;
    run(b, len, 0, &a, &fa, &ea);
    run(b, len, 1, l, rc_feed, rc_end);
    CHECK(memcmp(&a, l, sizeof a) == 0);
    CHECK(fa == *rc_feed && ea == *rc_end);
}

int main(void)
{
    static uint8_t b[65536];
    log_t l;
    int rf, re;

    /* good stream: three frames, one empty */
    size_t n = header(b, 1);
    n = frame(b, n, 0, 8, 255);
    n = frame(b, n, 1, 0, 255);
    n = frame(b, n, 2, 188, 255);
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 3 && l.errors == 0 && rf == 0 && re == 0);
    CHECK(l.seqs[2] == 2 && l.ns[2] == 188 && l.ns[1] == 0);

    /* truncated in the last frame: reported at that frame's marker */
    both(b, n - 3, &l, &rf, &re);
    CHECK(l.frames == 2 && l.errors == 1 && l.codes[0] == ORVS_WR_E_TRUNCATED && re == -1);
    CHECK(l.offsets[0] == 16u + 20u + 64u + 20u);

    /* oversized n: skipped by its length, the next frame is read */
    n = header(b, 1);
    size_t big_at = n;
    n = frame(b, n, 5, 1100, 255);
    n = frame(b, n, 6, 4, 255);
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 1 && l.seqs[0] == 6);
    CHECK(l.errors == 1 && l.codes[0] == ORVS_WR_E_OVERSIZE && l.offsets[0] == big_at + 18u);

    /* a bad channel drops its frame; the offset is that record's channel byte */
    n = header(b, 1);
    n = frame(b, n, 7, 8, 3);
    n = frame(b, n, 8, 8, 255);
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 1 && l.seqs[0] == 8);
    CHECK(l.codes[0] == ORVS_WR_E_CHANNEL && l.offsets[0] == 16u + 20u + 3u * 8u + 6u);

    /* garbage (with a partial marker) between frames: one marker error, resync */
    n = header(b, 1);
    n = frame(b, n, 1, 4, 255);
    size_t g = n;
    n = put(b, n, "xORVORxx", 8);
    n = frame(b, n, 2, 4, 255);
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 2 && l.errors == 1 && l.codes[0] == ORVS_WR_E_MARKER && l.offsets[0] == g);

    /* wrong magic, wrong version, bad header size: fatal, nothing delivered */
    n = header(b, 1);
    n = frame(b, n, 1, 4, 255);
    b[0] = 'X';
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 0 && l.errors == 1 && l.codes[0] == ORVS_WR_E_MAGIC && rf == -1);
    b[0] = 'O', b[4] = 2;
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 0 && l.codes[0] == ORVS_WR_E_VERSION && l.offsets[0] == 4u);
    b[4] = 1, b[6] = 8;
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 0 && l.codes[0] == ORVS_WR_E_HEADER && l.offsets[0] == 6u);

    /* header extension is skipped */
    n = header(b, 1);
    b[6] = 24;
    memset(b + 16, 0xAB, 8);
    n = frame(b, 24, 3, 4, 255);
    both(b, n, &l, &rf, &re);
    CHECK(l.frames == 1 && l.errors == 0 && l.seqs[0] == 3);

    if (g_fail) {
        return 1;
    }
    printf("test_window_reader: ok\n");
    return 0;
}
