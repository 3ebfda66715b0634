/* Reader of the ORVS sample-window stream (.orvw), incremental: bytes go in as they
 * arrive (file, pipe, stdin, any split), whole frames come out. Never trusts a length
 * it has not checked, never stops on a bad frame (it resynchronises on the next frame
 * marker), reports every problem with its byte offset.
 *
 * Format, version 1, little-endian (orvs/windows.py writes and reads the same):
 *   file header, 16 bytes:
 *     0  4  magic "ORVW"
 *     4  2  version (1)
 *     6  2  header_size (16; a reader skips bytes past the 16 it knows, up to 4096)
 *     8  1  plan the frames were acquired with (ORVS_PLAN_*, 0xFF = not stated)
 *     9  7  reserved (0)
 *   then frames, each 20 + 8 n bytes:
 *     0  4  marker "ORVF"
 *     4  8  t0_us   uint64  frame start [us since boot]
 *    12  4  seq     uint32  frame sequence number
 *    16  2  flags   uint16  ORVS_FRAME_* (bit 0 overrun)
 *    18  2  n       uint16  samples (0..ORVS_MAX_SAMPLES)
 *    20  8n records: t_ns uint32 [ns after t0], value uint16 (raw ADC), channel uint8
 *                    (1..8), reserved uint8 (0)
 */
#ifndef ORVS_WINDOW_READER_H
#define ORVS_WINDOW_READER_H

#include <stddef.h>
#include <stdint.h>

#include "orvs/frame.h"

#define ORVS_WIN_MAGIC "ORVW"
#define ORVS_WIN_MARKER "ORVF"
#define ORVS_WIN_VERSION 1u
#define ORVS_WIN_HEADER_SIZE 16u
#define ORVS_WIN_HEADER_MAX 4096u
#define ORVS_WIN_FRAME_HEADER 20u
#define ORVS_WIN_RECORD 8u
#define ORVS_WIN_PLAN_UNSET 0xFFu

typedef enum {
    ORVS_WR_E_MAGIC = 1,  /* fatal: not a window stream */
    ORVS_WR_E_VERSION,    /* fatal: a version this reader does not know */
    ORVS_WR_E_HEADER,     /* fatal: header_size out of range */
    ORVS_WR_E_MARKER,     /* bytes where a frame marker should be: skipped to the next marker */
    ORVS_WR_E_OVERSIZE,   /* n > ORVS_MAX_SAMPLES: frame skipped */
    ORVS_WR_E_CHANNEL,    /* a record's channel outside 1..8: frame dropped */
    ORVS_WR_E_TRUNCATED   /* stream ended inside a frame or the header */
} orvs_wr_error_t;

typedef struct {
    void (*on_frame)(void *ctx, const orvs_frame_t *f);
    /* offset: byte offset in the stream where the problem is; what: one line */
    void (*on_error)(void *ctx, orvs_wr_error_t code, uint64_t offset, const char *what);
    void *ctx;
} orvs_wr_sink_t;

typedef struct {
    uint8_t state;
    uint8_t plan;        /* from the file header (ORVS_WIN_PLAN_UNSET until read) */
    uint8_t header_done; /* file header read and good */
    uint8_t fatal;       /* header refused: the rest of the stream is ignored */
    uint8_t bad_channel; /* current frame has a bad record */
    uint8_t scan_match;  /* marker bytes matched while resynchronising */
    uint8_t _pad[2];
    uint8_t buf[ORVS_WIN_FRAME_HEADER];
    uint32_t have;       /* bytes in buf */
    uint32_t skip;       /* bytes still to skip (header extension, oversized frame) */
    uint64_t offset;     /* stream bytes consumed */
    uint64_t frame_off;  /* offset of the current frame's marker */
    uint16_t rec;        /* records of the current frame read so far */
    uint16_t _pad2[3];
    uint32_t frames_ok, frames_bad;
    orvs_frame_t frame;
} orvs_wr_t;

void orvs_wr_init(orvs_wr_t *r);

/* Consume len bytes. Returns 0, or -1 once the header was refused (fatal). */
int orvs_wr_feed(orvs_wr_t *r, const uint8_t *buf, size_t len, const orvs_wr_sink_t *sink);

/* End of stream: reports a truncated frame or header. Returns 0 if the stream
 * ended cleanly at a frame boundary after a good header, else -1. */
int orvs_wr_finish(orvs_wr_t *r, const orvs_wr_sink_t *sink);

#endif
