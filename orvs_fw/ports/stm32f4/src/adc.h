/* The ADC sample source: executes the core's acquisition plan segments into a frame.
 * Board (adc_spi.c): SPI1 to the 16-bit 8-channel ADC, one conversion = CS low,
 * command byte (ch - 1) << 5, two bytes MSB then LSB, CS high; conversions paced
 * by TIM2's update interrupt while the main loop processes the previous frame
 * (acq.c), or by busy-waiting on the cycle counter when TIM2 does not run (the
 * polled path, no overlap). Every sample carries its measured time.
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

/* Start seg's conversions, appended to f. Timer-paced (the board): returns at
 * once; the TIM2 interrupt converts, and after the last conversion calls
 * orvs_acq_segment_done() (acq.h) from interrupt context. Polled or replayed:
 * the conversions are done before it returns and orvs_adc_take_complete()
 * reports the segment (the main loop chains). Sets ORVS_FRAME_OVERRUN in
 * f->flags when a conversion was late, the SPI stalled or the frame is full. */
void orvs_adc_start(const orvs_segment_t *seg, orvs_frame_t *f);

/* Polled/replay sources: 1 (once) when the segment started last is complete and
 * its acquisition time has passed, with *at_cycles the cycle count when it was
 * (the replay: when the board would have finished it); 0 otherwise and always
 * on the timer path. */
int orvs_adc_take_complete(uint32_t *at_cycles);

/* The plan said the frame is complete. */
void orvs_adc_frame_end(orvs_frame_t *f);

/* 1 while a timer-paced segment is running (0 on the other paths). */
int orvs_adc_busy(void);

/* A timer-paced segment that has not finished by now has stalled: stop it and
 * flag its frame (never hang the loop). */
void orvs_adc_abort(orvs_frame_t *f);

void orvs_adc_stats(orvs_adc_stats_t *out);

/* The conversion period [ns] this source really samples at for a segment asking
 * period_ns (after orvs_adc_init): the DMA path's timer rounds it up to whole ns
 * steps (10750 ns for the 10638 ns of 94 ksps at 84 MHz); otherwise period_ns.
 * The beacon table's frequency defaults are locked to it (orvs_app_beacon_defaults). */
uint32_t orvs_adc_period_ns(uint32_t period_ns);

#endif
