/* Calibration table: inverse map (Xm, Ym) -> (angle_x, angle_y) on a regular grid,
 * looked up in O(1) with bilinear interpolation (no cell search).
 *
 * Binary format, version 1, little-endian, no padding:
 *   off size  field
 *     0   4   magic "ORVC"
 *     4   2   version (1)
 *     6   2   header_size (48)
 *     8   2   nx   grid nodes along Xm (2..129)
 *    10   2   ny   grid nodes along Ym (2..129)
 *    12   4   xm_min  float32, first node's Xm
 *    16   4   xm_max  float32, last node's Xm  (> xm_min)
 *    20   4   ym_min  float32
 *    24   4   ym_max  float32
 *    28   4   fov_half_rad float32, half FOV the table was made for
 *    32   4   table_id uint32 (chosen by the writer, e.g. a time stamp)
 *    36   4   sensor_id uint32 (0 = any)
 *    40   4   flags uint32 (0)
 *    44   4   reserved (0)
 *    48   8*nx*ny  nodes, row-major in Ym then Xm (node (i, j) at index j*nx + i),
 *                  each angle_x, angle_y float32 [rad]; a node with |angle_x| >=
 *                  ORVS_CAL_INVALID_RAD is outside the calibrated region
 *   end   4   CRC-32 (IEEE 802.3, reflected, init/xorout 0xFFFFFFFF) of all bytes before it
 * Total size = 48 + 8*nx*ny + 4. Written by orvs/caltable.py, read here.
 */
#ifndef ORVS_CALTABLE_H
#define ORVS_CALTABLE_H

#include <stddef.h>
#include <stdint.h>
#include "orvs/config.h"

#define ORVS_CAL_MAGIC "ORVC"
#define ORVS_CAL_VERSION 1u
#define ORVS_CAL_HEADER_SIZE 48u
#define ORVS_CAL_MAX_N 129u
#define ORVS_CAL_INVALID_RAD 4.0f
#define ORVS_CAL_MAX_BYTES (ORVS_CAL_HEADER_SIZE + 8u * ORVS_CAL_MAX_N * ORVS_CAL_MAX_N + 4u)

typedef struct {
    const uint8_t *nodes;   /* points into the caller's buffer (flash on the MCU) */
    uint16_t nx, ny;
    float xm_min, ym_min;
    float inv_dx, inv_dy;   /* 1 / node spacing */
    float fov_half_rad;
    uint32_t table_id, sensor_id, crc;
} orvs_caltable_t;

enum {
    ORVS_CAL_OK = 0,
    ORVS_CAL_E_SIZE = -1,     /* buffer shorter than the header or than the size it implies */
    ORVS_CAL_E_MAGIC = -2,
    ORVS_CAL_E_VERSION = -3,
    ORVS_CAL_E_GRID = -4,     /* nx/ny out of range, bounds not finite or not increasing */
    ORVS_CAL_E_CRC = -5,
    ORVS_CAL_E_FOV = -6,      /* table's FOV does not fit the sensor's */
    ORVS_CAL_E_NODE = -7      /* a node value not finite */
};

uint32_t orvs_crc32(const uint8_t *buf, size_t len);

/* Validate buf[0..len) and fill *t (which keeps a pointer into buf). cfg may be
 * NULL to skip the sensor fit check. Returns ORVS_CAL_OK or ORVS_CAL_E_*. *t is
 * untouched on failure. */
int orvs_caltable_load(const uint8_t *buf, size_t len, const orvs_config_t *cfg,
                       orvs_caltable_t *t);

/* Bilinear lookup. Returns 0 and the angles [rad] inside the calibrated region,
 * else ORVS_ST_OUT_OF_RANGE with the angles left unchanged. */
uint32_t orvs_caltable_lookup(const orvs_caltable_t *t, float xm, float ym,
                              float *angle_x, float *angle_y);

#endif
