/* The ADC sample source: executes the core's acquisition plan segments into a frame.
 * Board (adc_spi.c): SPI1 to the 16-bit 8-channel ADC, one conversion = CS low,
 * command byte (ch - 1) << 5, two bytes MSB then LSB, CS high; conversions paced
 * by TIM2's update interrupt, or by busy-waiting on the cycle counter when TIM2
 * does not run (the polled path). Every sample carries its measured time.
 * QEMU (adc_replay.c): the same interface replays sample windows linked into flash. */
#ifndef ORVS_STM32_ADC_H
#define ORVS_STM32_ADC_H

#include <stdint.h>
#include "clock.h"
#include "orvs/frame.h"
#include "orvs/plan.h"

typedef struct {
    uint32_t conversions;    /* since init */
    uint32_t late;           /* conversions started more than one period late */
    uint32_t spi_timeouts;   /* SPI transfers that never completed */
    uint8_t timer_paced;     /* 1: TIM2 interrupt, 0: polled */
    uint8_t replay;          /* 1: QEMU replay source */
} orvs_adc_stats_t;

void orvs_adc_init(const orvs_clock_t *clk);

/* Start a frame: t0_us, seq, n = 0, flags = 0. Returns 0 when the source has no
 * more frames (end of the replayed windows; never on the board). */
int orvs_adc_frame_begin(orvs_frame_t *f);

/* Append seg's conversions to f; sets ORVS_FRAME_OVERRUN in f->flags when a
 * conversion was late, the SPI stalled or the frame is full. */
void orvs_adc_acquire(const orvs_segment_t *seg, orvs_frame_t *f);

/* The plan said the frame is complete. */
void orvs_adc_frame_end(orvs_frame_t *f);

void orvs_adc_stats(orvs_adc_stats_t *out);

#endif
