/* Calibration table: writer in the test (the format of caltable.h, byte by
 * byte), round trip, bilinear lookup against a double-precision oracle, edges
 * (no i = 24 overrun: buffers are sized exactly, so ASan sees any read past the
 * end), invalid nodes, and every refusal code. */
#include <string.h>

#include "check.h"
#include "orvs/caltable.h"
#include "orvs/status.h"

#define NX 25
#define NY 25
#define TOTAL(nx, ny) (48 + 8 * (nx) * (ny) + 4)

static void wr16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void wr32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}
static void wrf(uint8_t *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    wr32(p, u);
}

static double node_ax(double xm, double ym) { return atan(0.268 * xm) + 0.01 * ym * ym; }
static double node_ay(double xm, double ym) { return atan(0.268 * ym) - 0.02 * xm; }

static void fix_crc(uint8_t *buf, int nx, int ny)
{
    size_t n = (size_t)TOTAL(nx, ny) - 4u;
    wr32(buf + n, orvs_crc32(buf, n));
}

/* A table on [-1, 1]^2 (grid xm_min..xm_max), fov 15 deg. */
static void make_table(uint8_t *buf, int nx, int ny, float lo, float hi)
{
    memcpy(buf, "ORVC", 4);
    wr16(buf + 4, 1);
    wr16(buf + 6, 48);
    wr16(buf + 8, (uint16_t)nx);
    wr16(buf + 10, (uint16_t)ny);
    wrf(buf + 12, lo);
    wrf(buf + 16, hi);
    wrf(buf + 20, lo);
    wrf(buf + 24, hi);
    wrf(buf + 28, 0.261799388f);
    wr32(buf + 32, 1234567u);
    wr32(buf + 36, 42u);
    wr32(buf + 40, 0u);
    wr32(buf + 44, 0u);
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            double xm = (double)(lo + (hi - lo) * (float)i / (float)(nx - 1));
            double ym = (double)(lo + (hi - lo) * (float)j / (float)(ny - 1));
            wrf(buf + 48 + 8 * (j * nx + i), (float)node_ax(xm, ym));
            wrf(buf + 48 + 8 * (j * nx + i) + 4, (float)node_ay(xm, ym));
        }
    fix_crc(buf, nx, ny);
}

static float node_f(const uint8_t *buf, int nx, int i, int j, int c)
{
    float f;
    memcpy(&f, buf + 48 + 8 * (j * nx + i) + 4 * c, 4);
    return f;
}

/* Bilinear oracle in double over the float nodes. */
static void oracle(const uint8_t *buf, int nx, int ny, double lo, double hi, double xm, double ym,
                   double *ax, double *ay)
{
    double u = (xm - lo) / (hi - lo) * (nx - 1), v = (ym - lo) / (hi - lo) * (ny - 1);
    int i = (int)u, j = (int)v;
    if (i > nx - 2)
        i = nx - 2;
    if (j > ny - 2)
        j = ny - 2;
    double fx = u - i, fy = v - j;
    for (int c = 0; c < 2; c++) {
        double r = (1 - fx) * (1 - fy) * (double)node_f(buf, nx, i, j, c) +
                   fx * (1 - fy) * (double)node_f(buf, nx, i + 1, j, c) +
                   (1 - fx) * fy * (double)node_f(buf, nx, i, j + 1, c) +
                   fx * fy * (double)node_f(buf, nx, i + 1, j + 1, c);
        *(c ? ay : ax) = r;
    }
}

static void test_crc32_known(void)
{
    /* the standard check value of CRC-32/IEEE: zlib.crc32(b"123456789") */
    CHECK_EQ_INT(orvs_crc32((const uint8_t *)"123456789", 9), 0xCBF43926u);
    CHECK_EQ_INT(orvs_crc32((const uint8_t *)"", 0), 0u);
}

static void test_round_trip_lookup(void)
{
    static uint8_t buf[TOTAL(NX, NY)];
    make_table(buf, NX, NY, -1.0f, 1.0f);
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    orvs_caltable_t t;
    CHECK_EQ_INT(orvs_caltable_load(buf, sizeof buf, &cfg, &t), ORVS_CAL_OK);
    CHECK_EQ_INT(t.nx, NX);
    CHECK_EQ_INT(t.ny, NY);
    CHECK_EQ_INT(t.table_id, 1234567u);
    CHECK_EQ_INT(t.sensor_id, 42u);
    CHECK(t.nodes == buf + 48);
    float ax, ay;
    /* at every node: the node */
    for (int j = 0; j < NY; j++)
        for (int i = 0; i < NX; i++) {
            float xm = -1.0f + 2.0f * (float)i / (NX - 1), ym = -1.0f + 2.0f * (float)j / (NY - 1);
            CHECK_EQ_INT(orvs_caltable_lookup(&t, xm, ym, &ax, &ay), 0);
            CHECK_NEAR(ax, node_f(buf, NX, i, j, 0), 2e-6);
            CHECK_NEAR(ay, node_f(buf, NX, i, j, 1), 2e-6);
        }
    /* anywhere: the bilinear oracle */
    for (int k = 0; k < 2000; k++) {
        double xm = -1.0 + 2.0 * ((k * 7919) % 10007) / 10006.0;
        double ym = -1.0 + 2.0 * ((k * 104729) % 10009) / 10008.0;
        double ox = 0.0, oy = 0.0;
        oracle(buf, NX, NY, -1.0, 1.0, xm, ym, &ox, &oy);
        CHECK_EQ_INT(orvs_caltable_lookup(&t, (float)xm, (float)ym, &ax, &ay), 0);
        CHECK_NEAR(ax, ox, 2e-6);
        CHECK_NEAR(ay, oy, 2e-6);
    }
    /* edges: xm = xm_max uses the last cell, never node 25 (the listing's i = 24 case) */
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 1.0f, 1.0f, &ax, &ay), 0);
    CHECK_NEAR(ax, node_f(buf, NX, NX - 1, NY - 1, 0), 1e-6);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 1.0f, -1.0f, &ax, &ay), 0);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, -1.0f, 1.0f, &ax, &ay), 0);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 0.99999994f, 0.99999994f, &ax, &ay), 0);
    /* out of range: angles untouched */
    ax = ay = 7.0f;
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 1.01f, 0.0f, &ax, &ay), ORVS_ST_OUT_OF_RANGE);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 0.0f, -1.01f, &ax, &ay), ORVS_ST_OUT_OF_RANGE);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, NAN, 0.0f, &ax, &ay), ORVS_ST_OUT_OF_RANGE);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 0.0f, INFINITY, &ax, &ay), ORVS_ST_OUT_OF_RANGE);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, -1e30f, 1e30f, &ax, &ay), ORVS_ST_OUT_OF_RANGE);
    CHECK_EQ_INT(orvs_caltable_lookup(NULL, 0.0f, 0.0f, &ax, &ay), ORVS_ST_OUT_OF_RANGE);
    CHECK(ax == 7.0f && ay == 7.0f);
    /* a longer buffer (a flash sector) is fine */
    static uint8_t sector[TOTAL(NX, NY) + 100];
    memcpy(sector, buf, sizeof buf);
    memset(sector + sizeof buf, 0xFF, 100);
    CHECK_EQ_INT(orvs_caltable_load(sector, sizeof sector, &cfg, &t), ORVS_CAL_OK);
    /* smallest grid, 2 x 2 */
    uint8_t small[TOTAL(2, 2)];
    make_table(small, 2, 2, -0.5f, 0.5f);
    CHECK_EQ_INT(orvs_caltable_load(small, sizeof small, &cfg, &t), ORVS_CAL_OK);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 0.5f, 0.5f, &ax, &ay), 0);
    CHECK_NEAR(ax, node_f(small, 2, 1, 1, 0), 1e-6);
}

static void test_invalid_nodes(void)
{
    static uint8_t buf[TOTAL(NX, NY)];
    make_table(buf, NX, NY, -1.0f, 1.0f);
    /* node (i=20, j=10) outside the calibrated region */
    wrf(buf + 48 + 8 * (10 * NX + 20), ORVS_CAL_INVALID_RAD);
    wrf(buf + 48 + 8 * (10 * NX + 20) + 4, ORVS_CAL_INVALID_RAD);
    fix_crc(buf, NX, NY);
    orvs_caltable_t t;
    CHECK_EQ_INT(orvs_caltable_load(buf, sizeof buf, NULL, &t), ORVS_CAL_OK);
    const float d = 2.0f / (NX - 1);
    float ax = 5.0f, ay = 5.0f;
    float x20 = -1.0f + 20 * d, y10 = -1.0f + 10 * d;
    /* all four cells around it are out of range */
    CHECK_EQ_INT(orvs_caltable_lookup(&t, x20 + 0.3f * d, y10 + 0.3f * d, &ax, &ay),
                 ORVS_ST_OUT_OF_RANGE);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, x20 - 0.3f * d, y10 - 0.3f * d, &ax, &ay),
                 ORVS_ST_OUT_OF_RANGE);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, x20 - 0.3f * d, y10 + 0.3f * d, &ax, &ay),
                 ORVS_ST_OUT_OF_RANGE);
    CHECK(ax == 5.0f);
    /* a cell not touching it is fine */
    CHECK_EQ_INT(orvs_caltable_lookup(&t, x20 + 1.5f * d, y10 + 0.5f * d, &ax, &ay), 0);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, 0.0f, 0.0f, &ax, &ay), 0);
    /* only the sign of |angle| >= sentinel matters: a negative sentinel too */
    wrf(buf + 48 + 8 * (10 * NX + 20), -5.0f);
    fix_crc(buf, NX, NY);
    CHECK_EQ_INT(orvs_caltable_load(buf, sizeof buf, NULL, &t), ORVS_CAL_OK);
    CHECK_EQ_INT(orvs_caltable_lookup(&t, x20 + 0.3f * d, y10 + 0.3f * d, &ax, &ay),
                 ORVS_ST_OUT_OF_RANGE);
}

static void expect_load(uint8_t *buf, size_t len, const orvs_config_t *cfg, int code)
{
    orvs_caltable_t t, before;
    memset(&t, 0xA5, sizeof t);
    before = t;
    CHECK_EQ_INT(orvs_caltable_load(buf, len, cfg, &t), code);
    CHECK(memcmp(&t, &before, sizeof t) == 0);  /* untouched on failure */
}

static void test_refusals(void)
{
    static uint8_t good[TOTAL(NX, NY)], buf[TOTAL(NX, NY)];
    make_table(good, NX, NY, -1.0f, 1.0f);
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    /* CRC: any flipped bit in the id fields, the nodes or the CRC itself */
    const size_t offs[6] = {32, 44, 48, 48 + 8 * 300 + 3, sizeof good - 5, sizeof good - 1};
    for (int i = 0; i < 6; i++) {
        memcpy(buf, good, sizeof buf);
        buf[offs[i]] ^= 0x10;
        expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_CRC);
    }
    expect_load(good, sizeof good - 1, &cfg, ORVS_CAL_E_SIZE);
    expect_load(good, 20, &cfg, ORVS_CAL_E_SIZE);
    expect_load(good, 0, &cfg, ORVS_CAL_E_SIZE);
    expect_load(NULL, sizeof good, &cfg, ORVS_CAL_E_SIZE);
    memcpy(buf, good, sizeof buf);
    buf[0] = 'X';
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_MAGIC);
    memcpy(buf, good, sizeof buf);
    wr16(buf + 4, 2);
    fix_crc(buf, NX, NY);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_VERSION);
    memcpy(buf, good, sizeof buf);
    wr16(buf + 6, 40);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_VERSION);
    memcpy(buf, good, sizeof buf);
    wr16(buf + 8, 1);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_GRID);
    memcpy(buf, good, sizeof buf);
    wr16(buf + 10, 130);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_GRID);
    memcpy(buf, good, sizeof buf);
    wr16(buf + 8, 26);  /* implies more bytes than given */
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_SIZE);
    memcpy(buf, good, sizeof buf);
    wrf(buf + 16, -1.0f);  /* xm_max == xm_min */
    fix_crc(buf, NX, NY);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_GRID);
    memcpy(buf, good, sizeof buf);
    wrf(buf + 20, NAN);
    fix_crc(buf, NX, NY);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_GRID);
    /* FOV: claims more than the sensor sees; or degrees written as radians */
    memcpy(buf, good, sizeof buf);
    wrf(buf + 28, 0.5f);
    fix_crc(buf, NX, NY);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_FOV);
    orvs_caltable_t t;
    CHECK_EQ_INT(orvs_caltable_load(buf, sizeof buf, NULL, &t), ORVS_CAL_OK);  /* no fit check */
    wrf(buf + 28, 15.0f);
    fix_crc(buf, NX, NY);
    expect_load(buf, sizeof buf, NULL, ORVS_CAL_E_FOV);
    /* the 12 deg housing on the 15 deg design fits */
    wrf(buf + 28, 0.20943951f);
    fix_crc(buf, NX, NY);
    CHECK_EQ_INT(orvs_caltable_load(buf, sizeof buf, &cfg, &t), ORVS_CAL_OK);
    /* a node not finite */
    memcpy(buf, good, sizeof buf);
    wrf(buf + 48 + 8 * 77 + 4, INFINITY);
    fix_crc(buf, NX, NY);
    expect_load(buf, sizeof buf, &cfg, ORVS_CAL_E_NODE);
}

int main(void)
{
    RUN(test_crc32_known);
    RUN(test_round_trip_lookup);
    RUN(test_invalid_nodes);
    RUN(test_refusals);
    return CHECK_DONE();
}
