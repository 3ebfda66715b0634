/* caltable.c: the calibration table (format in caltable.h). Owns validation of
 * an offered buffer (refuse anything that is not exactly a table for this
 * sensor: size, magic, version, grid, CRC, FOV, node values) and the O(1)
 * bilinear lookup. The lookup computes the cell index from the grid spacing and
 * clamps it to [0, n-2], so there is no search that can fail and no index that
 * can step past the last node (the thesis listing's i = 24 overrun). */
#include "orvs/caltable.h"

#include <math.h>
#include <string.h>

#include "orvs/status.h"

static uint16_t rd_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static uint32_t rd_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static float rd_f32(const uint8_t *p)
{
    uint32_t u = rd_u32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

/* Ratios live in [-1, 1]; a little slack for tables extrapolated past the edge.
 * The minimum span keeps 1/spacing finite. */
#define CAL_BOUND 2.0f
#define CAL_MIN_SPAN 1e-4f

static int bounds_ok(float lo, float hi)
{
    return isfinite(lo) && isfinite(hi) && lo >= -CAL_BOUND && hi <= CAL_BOUND &&
           hi - lo >= CAL_MIN_SPAN;
}

int orvs_caltable_load(const uint8_t *buf, size_t len, const orvs_config_t *cfg,
                       orvs_caltable_t *t)
{
    if (buf == NULL || t == NULL || len < ORVS_CAL_HEADER_SIZE + 4u)
        return ORVS_CAL_E_SIZE;
    if (memcmp(buf, ORVS_CAL_MAGIC, 4) != 0)
        return ORVS_CAL_E_MAGIC;
    if (rd_u16(buf + 4) != ORVS_CAL_VERSION || rd_u16(buf + 6) != ORVS_CAL_HEADER_SIZE)
        return ORVS_CAL_E_VERSION;
    uint16_t nx = rd_u16(buf + 8), ny = rd_u16(buf + 10);
    if (nx < 2u || ny < 2u || nx > ORVS_CAL_MAX_N || ny > ORVS_CAL_MAX_N)
        return ORVS_CAL_E_GRID;
    size_t body = (size_t)8u * nx * ny;
    size_t total = ORVS_CAL_HEADER_SIZE + body + 4u;
    if (len < total)
        return ORVS_CAL_E_SIZE;  /* a longer buffer (a flash sector) is fine */
    if (orvs_crc32(buf, total - 4u) != rd_u32(buf + total - 4u))
        return ORVS_CAL_E_CRC;
    float xm_min = rd_f32(buf + 12), xm_max = rd_f32(buf + 16);
    float ym_min = rd_f32(buf + 20), ym_max = rd_f32(buf + 24);
    if (!bounds_ok(xm_min, xm_max) || !bounds_ok(ym_min, ym_max))
        return ORVS_CAL_E_GRID;
    float fov = rd_f32(buf + 28);
    if (!(isfinite(fov) && fov > 0.0f && fov < 1.5f))
        return ORVS_CAL_E_FOV;
    /* Fit: a table made for a smaller FOV (e.g. the 12 deg housing on the 15 deg
     * design) is fine; one claiming more than the sensor sees, or so much less that
     * it is likely in the wrong units, is not for this sensor. */
    if (cfg != NULL && (fov > cfg->fov_half_rad * 1.05f || fov < cfg->fov_half_rad * 0.25f))
        return ORVS_CAL_E_FOV;
    const uint8_t *nodes = buf + ORVS_CAL_HEADER_SIZE;
    for (size_t k = 0; k < (size_t)2u * nx * ny; k++) {
        if (!isfinite(rd_f32(nodes + 4u * k)))
            return ORVS_CAL_E_NODE;
    }
    t->nodes = nodes;
    t->nx = nx;
    t->ny = ny;
    t->xm_min = xm_min;
    t->ym_min = ym_min;
    t->inv_dx = (float)(nx - 1u) / (xm_max - xm_min);
    t->inv_dy = (float)(ny - 1u) / (ym_max - ym_min);
    t->fov_half_rad = fov;
    t->table_id = rd_u32(buf + 32);
    t->sensor_id = rd_u32(buf + 36);
    t->crc = rd_u32(buf + total - 4u);
    return ORVS_CAL_OK;
}

/* Position along one axis -> cell index in [0, n-2] and fraction in [0, 1].
 * Returns 0 when outside [0, n-1] (NaN included: the comparisons fail). */
static int cell(float x, float x0, float inv_d, uint16_t n, uint16_t *i, float *frac)
{
    float u = (x - x0) * inv_d;
    float last = (float)(n - 1u);
    if (u > last && u <= last + 1e-4f)
        u = last;  /* x == the last node's bound, rounded just past it */
    if (u < 0.0f && u >= -1e-4f)
        u = 0.0f;
    if (!(u >= 0.0f && u <= last))
        return 0;
    uint16_t k = (uint16_t)u;  /* 0 <= u <= n-1 <= 128: the cast is defined */
    if (k > n - 2u)
        k = (uint16_t)(n - 2u);
    *i = k;
    *frac = u - (float)k;
    return 1;
}

uint32_t orvs_caltable_lookup(const orvs_caltable_t *t, float xm, float ym,
                              float *angle_x, float *angle_y)
{
    uint16_t i, j;
    float fx, fy;
    if (t == NULL || t->nodes == NULL || !cell(xm, t->xm_min, t->inv_dx, t->nx, &i, &fx) ||
        !cell(ym, t->ym_min, t->inv_dy, t->ny, &j, &fy))
        return ORVS_ST_OUT_OF_RANGE;
    const float w[4] = {(1.0f - fx) * (1.0f - fy), fx * (1.0f - fy), (1.0f - fx) * fy, fx * fy};
    const uint16_t ci[4] = {i, (uint16_t)(i + 1u), i, (uint16_t)(i + 1u)};
    const uint16_t cj[4] = {j, j, (uint16_t)(j + 1u), (uint16_t)(j + 1u)};
    float ax = 0.0f, ay = 0.0f;
    for (int c = 0; c < 4; c++) {
        if (w[c] == 0.0f)
            continue;  /* exactly on a cell edge: the far corners do not matter */
        const uint8_t *p = t->nodes + 8u * ((size_t)cj[c] * t->nx + ci[c]);
        float nxv = rd_f32(p), nyv = rd_f32(p + 4);
        /* Any corner outside the calibrated region: the point is too. */
        if (!(fabsf(nxv) < ORVS_CAL_INVALID_RAD && fabsf(nyv) < ORVS_CAL_INVALID_RAD))
            return ORVS_ST_OUT_OF_RANGE;
        ax += w[c] * nxv;
        ay += w[c] * nyv;
    }
    *angle_x = ax;
    *angle_y = ay;
    return 0u;
}
