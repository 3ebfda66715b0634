/* Measurement status bits: the firmware's only way of saying "this is not a
 * good number". They replace the thesis listing's magic outputs 999 / 998 /
 * 997 / 996; every numeric field of a measurement is finite whatever the bits. */
#ifndef ORVS_STATUS_H
#define ORVS_STATUS_H

#include <stdint.h>

enum orvs_status_bit {
    ORVS_ST_SAT_X         = 1u << 0,  /* X pair saturated in every stage sampled */
    ORVS_ST_SAT_Y         = 1u << 1,  /* Y pair saturated in every stage sampled */
    ORVS_ST_NO_SIGNAL_X   = 1u << 2,  /* X amplitude sum zero or SNR below cfg->min_snr */
    ORVS_ST_NO_SIGNAL_Y   = 1u << 3,
    ORVS_ST_OUT_OF_RANGE  = 1u << 4,  /* (Xm, Ym) outside the calibrated region */
    ORVS_ST_UNCALIBRATED  = 1u << 5,  /* no valid table: angles from the nominal lens model */
    ORVS_ST_TABLE_CORRUPT = 1u << 6,  /* a table was offered and refused (CRC, version, fit) */
    ORVS_ST_OVERRUN       = 1u << 7,  /* samples missing or late: the frame is incomplete */
    ORVS_ST_BAD_INPUT     = 1u << 8,  /* malformed frame (channel out of range, too few samples) */
    ORVS_ST_CLOCK_FALLBACK= 1u << 9,  /* port: HSE failed, running from HSI (timing off spec) */
    /* several beacons (orvs_process_frame_beacons), per beacon; never set in the
     * single-beacon mode: */
    ORVS_ST_SWITCHING     = 1u << 10, /* a beacon switched on or off inside a window of this
                                         measurement (the guard comb tripped): that window was
                                         left out of every beacon's average on that axis, so
                                         no beacon gets a window in which another was seen;
                                         NO_SIGNAL where nothing was left (the mask covers it) */
    ORVS_ST_FREQ_UNLOCKED = 1u << 11  /* this beacon's frequency not tracked yet: fitted at
                                         the table's nominal (within its tol); informational */
};

/* Bits that make the angles unusable. UNCALIBRATED and CLOCK_FALLBACK do not:
 * the angles are then less accurate, not wrong. */
#define ORVS_ST_INVALID_MASK (ORVS_ST_SAT_X | ORVS_ST_SAT_Y | ORVS_ST_NO_SIGNAL_X | \
                              ORVS_ST_NO_SIGNAL_Y | ORVS_ST_OUT_OF_RANGE | \
                              ORVS_ST_OVERRUN | ORVS_ST_BAD_INPUT)

#endif
