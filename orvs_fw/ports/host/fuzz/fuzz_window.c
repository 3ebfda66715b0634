/* libFuzzer target: the .orvw window reader (window_reader.c), fed the input in
 * chunks whose sizes come from the input's first byte, then finished as at EOF.
 * Checks what the host port relies on: every frame delivered has n <= ORVS_MAX_SAMPLES
 * and channels 1..8, offsets never exceed the bytes fed, fatal errors stay fatal. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "window_reader.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

typedef struct {
    uint64_t fed;
    uint32_t frames, errors;
    int fatal_seen;
} ctx_t;

static void on_frame(void *c, const orvs_frame_t *f)
{
    ctx_t *x = c;
    if (x->fatal_seen || f->n > ORVS_MAX_SAMPLES) {
        abort();
    }
    for (uint16_t i = 0; i < f->n; i++) {
        if (f->s[i].channel < 1u || f->s[i].channel > ORVS_NUM_CHANNELS) {
            abort();
        }
    }
    x->frames++;
}

static void on_error(void *c, orvs_wr_error_t code, uint64_t offset, const char *what)
{
    ctx_t *x = c;
    if (offset > x->fed || what == NULL || what[0] == '\0') {
        abort();
    }
    if (code == ORVS_WR_E_MAGIC || code == ORVS_WR_E_VERSION || code == ORVS_WR_E_HEADER) {
        x->fatal_seen = 1;
    }
    x->errors++;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static orvs_wr_t r;
    if (size == 0) {
        return 0;
    }
    size_t chunk = (size_t)data[0] + 1u; /* 1..256-byte reads, like a pipe */
    data++, size--;
    ctx_t x;
    memset(&x, 0, sizeof x);
    orvs_wr_sink_t sink = {.on_frame = on_frame, .on_error = on_error, .ctx = &x};
    orvs_wr_init(&r);
    size_t off = 0;
    while (off < size) {
        size_t n = size - off < chunk ? size - off : chunk;
        x.fed += n; /* offsets are reported after the bytes that reveal the problem */
        int rc = orvs_wr_feed(&r, data + off, n, &sink);
        if (rc != 0 && !x.fatal_seen) {
            abort();
        }
        off += n;
    }
    orvs_wr_finish(&r, &sink);
    if (r.frames_ok != x.frames || r.offset > size) {
        abort();
    }
    return 0;
}
