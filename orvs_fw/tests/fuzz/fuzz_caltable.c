/* fuzz_caltable: libFuzzer target for the table loader and lookup.
 * Each input is offered as is (with and without the sensor fit check) and once
 * more with its CRC made valid, so mutations reach the checks behind the CRC.
 * Whenever a table loads, lookups over the grid, its edges, outside it and at
 * non-finite points must return finite angles. The input buffers are exactly
 * their size on the heap (ASan sees any read past the end). */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "orvs/caltable.h"
#include "orvs/config.h"
#include "orvs/status.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void probe(const orvs_caltable_t *t, const uint8_t *data, size_t size)
{
    static const float special[] = {-1.0f, 1.0f, 0.0f, -2.0f, 2.0f, 1e30f, -1e30f,
                                    NAN, INFINITY, -INFINITY, 0.99999994f, -0.99999994f};
    float xs[12 + 17];
    size_t nx = 0;
    for (size_t i = 0; i < sizeof special / sizeof special[0]; i++)
        xs[nx++] = special[i];
    for (int i = 0; i < 17; i++)
        xs[nx++] = -1.2f + 2.4f * (float)i / 16.0f;
    for (size_t i = 0; i < nx; i++)
        for (size_t j = 0; j < nx; j++) {
            float ax = 0.0f, ay = 0.0f;
            uint32_t st = orvs_caltable_lookup(t, xs[i], xs[j], &ax, &ay);
            if (st != 0u && st != ORVS_ST_OUT_OF_RANGE)
                abort();
            if (st == 0u && !(isfinite(ax) && isfinite(ay)))
                abort();
        }
    /* points taken from the input's tail */
    for (size_t k = 0; k + 8 <= size && k < 256; k += 8) {
        float x, y, ax = 0.0f, ay = 0.0f;
        memcpy(&x, data + size - 8 - k, 4);
        memcpy(&y, data + size - 4 - k, 4);
        if (orvs_caltable_lookup(t, x, y, &ax, &ay) == 0u && !(isfinite(ax) && isfinite(ay)))
            abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size > ORVS_CAL_MAX_BYTES + 64u)
        return 0;
    orvs_config_t cfg;
    orvs_config_default(&cfg);
    uint8_t *buf = malloc(size ? size : 1u);
    if (buf == NULL)
        return 0;
    memcpy(buf, data, size);
    orvs_caltable_t t;
    if (orvs_caltable_load(buf, size, &cfg, &t) == ORVS_CAL_OK)
        probe(&t, buf, size);
    if (orvs_caltable_load(buf, size, NULL, &t) == ORVS_CAL_OK)
        probe(&t, buf, size);
    /* The same bytes with a valid CRC where the header says the table ends. */
    if (size >= ORVS_CAL_HEADER_SIZE + 4u) {
        size_t nx = (size_t)(buf[8] | (buf[9] << 8)), ny = (size_t)(buf[10] | (buf[11] << 8));
        size_t total = ORVS_CAL_HEADER_SIZE + 8u * nx * ny + 4u;
        if (nx <= ORVS_CAL_MAX_N && ny <= ORVS_CAL_MAX_N && total <= size) {
            uint32_t crc = orvs_crc32(buf, total - 4u);
            for (int i = 0; i < 4; i++)
                buf[total - 4u + (size_t)i] = (uint8_t)(crc >> (8 * i));
            int rc = orvs_caltable_load(buf, size, &cfg, &t);
            if (rc == ORVS_CAL_E_CRC)
                abort();  /* the CRC was just made valid */
            if (rc == ORVS_CAL_OK)
                probe(&t, buf, size);
            if (orvs_caltable_load(buf, size, NULL, &t) == ORVS_CAL_OK)
                probe(&t, buf, size);
        }
    }
    free(buf);
    return 0;
}
