/* A frame: the samples one measurement is computed from, each at its true time.
 * Interleaved channels are not simultaneous; the estimators use t_ns. */
#ifndef ORVS_FRAME_H
#define ORVS_FRAME_H

#include <stdint.h>

#define ORVS_NUM_CHANNELS 8
#define ORVS_MAX_SAMPLES 1024   /* thesis plan worst case: 4 pair windows x 2.1 ms x 94 ksps ~ 790 */

/* ADC channels (1-based, as on the board): 1/2 X pair stage 3, 3/4 Y pair stage 3,
 * 5/6 X pair stage 2, 7/8 Y pair stage 2. Command byte = (ch - 1) << 5. */
#define ORVS_ADC_CMD(ch) ((uint8_t)(((ch) - 1u) << 5))

typedef struct {
    uint32_t t_ns;     /* sample time relative to frame t0 [ns] */
    uint16_t value;    /* raw 16-bit ADC result */
    uint8_t channel;   /* 1..8 */
    uint8_t _pad;
} orvs_sample_t;

typedef struct {
    uint64_t t0_us;    /* frame start, microseconds since boot */
    uint32_t seq;      /* frame sequence number from the sampler */
    uint16_t n;        /* valid samples in s[] */
    uint16_t flags;    /* ORVS_FRAME_* */
    orvs_sample_t s[ORVS_MAX_SAMPLES];
} orvs_frame_t;

enum { ORVS_FRAME_OVERRUN = 1u << 0 };  /* sampler missed conversions in this frame */

#endif
