/* libFuzzer target: the app's MAVLink input (orvs_app_on_rx): parameters, table
 * upload (BEGIN/DATA -> ACK, CRC and orvs_caltable_load before commit) and readback.
 *
 * Input byte 0 picks the mode (bit 1: the rest is also offered as the stored
 * table at boot, through orvs_app_init):
 *   bit 0 clear: the rest is raw bytes on the link (framing, CRC, foreign ids, garbage);
 *   bit 0 set:   the rest is a script of commands the harness packs into valid MAVLink
 *         (with correct CRCs) so the fuzzer reaches the handlers' logic: PARAM_SET
 *         with fuzzed names and float bits, reads, list, a table upload whose
 *         header and nodes come from the input and whose CRC is right or
 *         deliberately wrong, out-of-order chunks, reads at fuzzed offsets, and
 *         raw garbage in between. Chunks are fed in fuzzed split sizes.
 * Checks: every packet the app sends has a good CRC and fits one packet; the
 * app's counters stay consistent; a committed table is one orvs_caltable_load accepts. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "orvs_app/app.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static orvs_app_t g_app;
static mavlink_status_t g_out_status;
static mavlink_message_t g_out_msg;
static uint8_t g_table[ORVS_APP_TABLE_CAP];
static int g_store_fail;

static void out_write(void *ctx, const uint8_t *buf, uint16_t len)
{
    (void)ctx;
    if (len == 0u || len > MAVLINK_MAX_PACKET_LEN) {
        abort();
    }
    /* the app sends whole, valid packets: a checker parser must accept each one */
    uint8_t got = 0;
    for (uint16_t i = 0; i < len; i++) {
        uint8_t r = mavlink_frame_char_buffer(&g_out_msg, &g_out_status, buf[i], NULL, NULL);
        if (r == MAVLINK_FRAMING_OK) {
            got++;
        } else if (r != MAVLINK_FRAMING_INCOMPLETE) {
            abort();
        }
    }
    if (got != 1u) {
        abort();
    }
}

static int store(void *ctx, const uint8_t *buf, uint32_t len)
{
    (void)ctx;
    if (len > sizeof g_table) {
        abort();
    }
    if (g_store_fail) {
        return -1;
    }
    memcpy(g_table, buf, len);
    return 0;
}

typedef struct {
    const uint8_t *p;
    size_t n;
} cursor_t;

static uint8_t take8(cursor_t *c)
{
    if (c->n == 0u) {
        return 0;
    }
    c->n--;
    return *c->p++;
}

static uint32_t take32(cursor_t *c)
{
    uint32_t v = 0;
    for (int i = 0; i < 4; i++) {
        v |= (uint32_t)take8(c) << (8 * i);
    }
    return v;
}

static void feed(orvs_app_t *app, const uint8_t *buf, size_t len, uint8_t split)
{
    size_t step = (size_t)(split % 64u) + 1u;
    for (size_t off = 0; off < len; off += step) {
        size_t n = len - off < step ? len - off : step;
        orvs_app_on_rx(app, buf + off, (uint16_t)n);
    }
}

static void feed_msg(orvs_app_t *app, mavlink_message_t *m, uint8_t split)
{
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(buf, m);
    feed(app, buf, len, split);
}

static void put32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        p[i] = (uint8_t)(v >> (8 * i));
    }
}

/* A table built from the input: valid magic/version/header size, fuzzed grid,
 * bounds, nodes; CRC right unless the script asks otherwise. */
static uint32_t build_table(cursor_t *c, uint8_t *t, int good_crc)
{
    uint16_t nx = (uint16_t)(take8(c) % 12u), ny = (uint16_t)(take8(c) % 12u);
    uint32_t size = ORVS_CAL_HEADER_SIZE + 8u * nx * ny + 4u;
    if (size > ORVS_APP_TABLE_CAP) {
        return 0;
    }
    memset(t, 0, size);
    memcpy(t, ORVS_CAL_MAGIC, 4);
    t[4] = 1, t[6] = (uint8_t)ORVS_CAL_HEADER_SIZE;
    t[8] = (uint8_t)nx, t[10] = (uint8_t)ny;
    for (uint32_t i = 12; i < 48; i++) {
        t[i] = take8(c);
    }
    for (uint32_t i = ORVS_CAL_HEADER_SIZE; i + 4u < size; i++) {
        t[i] = take8(c);
    }
    uint32_t crc = orvs_crc32(t, size - 4u);
    put32(t + size - 4u, good_crc ? crc : crc ^ 0x1u);
    return size;
}

static void run_script(orvs_app_t *app, cursor_t *c)
{
    static uint8_t table[ORVS_APP_TABLE_CAP];
    mavlink_status_t st;
    mavlink_message_t m;
    memset(&st, 0, sizeof st);
    uint32_t tsize = 0;
    while (c->n > 0u) {
        uint8_t op = take8(c), split = take8(c);
        uint8_t tsys = (take8(c) & 1u) ? app->sysid : take8(c);
        switch (op % 9u) {
        case 0: { /* PARAM_SET: name by index or fuzzed bytes, value from raw float bits */
            char id[16];
            memset(id, 0, sizeof id);
            uint8_t k = take8(c);
            const char *name = orvs_app_param_name(k % (ORVS_APP_P_COUNT + 1u));
            if (name != NULL) {
                memcpy(id, name, strlen(name));
            } else {
                for (int i = 0; i < 16; i++) id[i] = (char)take8(c);
            }
            uint32_t bits = take32(c);
            float v;
            memcpy(&v, &bits, sizeof v);
            mavlink_msg_param_set_pack_status(255, 190, &st, &m, tsys, 0, id, v, MAV_PARAM_TYPE_REAL32);
            break;
        }
        case 1: {
            char id[16];
            memset(id, 0, sizeof id);
            int16_t idx = (int16_t)(int8_t)take8(c);
            mavlink_msg_param_request_read_pack_status(255, 190, &st, &m, tsys, 0, id, idx);
            break;
        }
        case 2: mavlink_msg_param_request_list_pack_status(255, 190, &st, &m, tsys, 0); break;
        case 3: { /* BEGIN for a table built from the input */
            tsize = build_table(c, table, take8(c) != 0u);
            uint32_t announced = (take8(c) & 7u) == 0u ? take32(c) : tsize;
            mavlink_msg_orvs_table_begin_pack_status(255, 190, &st, &m, tsys, 0, announced,
                                                     tsize ? orvs_crc32(table, tsize - 4u) : 0u,
                                                     take32(c));
            break;
        }
        case 4: { /* the whole table in chunks of a fuzzed size, maybe one out of order */
            uint8_t chunk = (uint8_t)(take8(c) % 185u + 16u); /* 16..200: bounded work per input */
            uint8_t skip_at = take8(c);
            uint8_t k = 0;
            for (uint32_t off = 0; off < tsize; off += chunk, k++) {
                uint8_t len = (uint8_t)(tsize - off < chunk ? tsize - off : chunk);
                uint32_t o = (k == skip_at) ? off + 1u : off;
                mavlink_msg_orvs_table_data_pack_status(255, 190, &st, &m, tsys, 0, o, len,
                                                        table + off);
                feed_msg(app, &m, split);
            }
            continue;
        }
        case 5: { /* one chunk at a fuzzed offset and length */
            uint8_t buf[200];
            memset(buf, 0, sizeof buf);
            uint32_t off = take32(c);
            uint8_t len = take8(c);
            for (int i = 0; i < 8; i++) buf[i] = take8(c);
            mavlink_msg_orvs_table_data_pack_status(255, 190, &st, &m, tsys, 0, off, len, buf);
            break;
        }
        case 6: {
            uint32_t off = (take8(c) & 1u) ? take32(c) : (uint32_t)take8(c) * 200u;
            mavlink_msg_orvs_table_read_pack_status(255, 190, &st, &m, tsys, 0, off, take8(c));
            break;
        }
        case 7: { /* raw garbage on the link */
            uint8_t n = take8(c) % 48u;
            uint8_t buf[48];
            for (uint8_t i = 0; i < n; i++) buf[i] = take8(c);
            feed(app, buf, n, split);
            continue;
        }
        default: g_store_fail = take8(c) & 1u; continue;
        }
        feed_msg(app, &m, split);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size == 0u) {
        return 0;
    }
    static const orvs_app_io_t io = {.write = out_write, .table_store = store, .ctx = NULL};
    memset(&g_out_status, 0, sizeof g_out_status);
    g_store_fail = 0;
    /* bit 1: the input also serves as the stored table the app boots with */
    orvs_app_init(&g_app, &io, (data[0] & 2u) ? data + 1 : NULL, (uint32_t)(size - 1u));
    if (g_app.table_valid) {
        memcpy(g_table, g_app.table_buf, g_app.table_len);
    }
    cursor_t c = {data + 1, size - 1u};
    if (data[0] & 1u) {
        run_script(&g_app, &c);
    } else {
        feed(&g_app, c.p, c.n, data[0] >> 1);
    }
    const orvs_app_counters_t *n = &g_app.n;
    if (n->bad_mavlink != n->rx_crc_errors + n->rx_parse_errors + n->rx_refused) {
        abort();
    }
    if (g_app.table_valid) {
        orvs_caltable_t t;
        if (orvs_caltable_load(g_app.table_buf, g_app.table_len, &g_app.cfg, &t) != ORVS_CAL_OK ||
            memcmp(g_table, g_app.table_buf, g_app.table_len) != 0) {
            abort();
        }
    }
    for (unsigned i = 0; i < ORVS_APP_P_COUNT; i++) {
        if (g_app.params[i] != g_app.params[i]) { /* NaN never accepted */
            abort();
        }
    }
    return 0;
}
