/* orvs_app: measurement output, HEARTBEAT / ORVS_STATUS, parameters and the
 * calibration table service over MAVLink (see include/orvs_app/app.h). */
#include "orvs_app/app.h"

#include <math.h>
#include <string.h>

#include "orvs/status.h"
#include "orvs_app_plan.h" /* generated: ORVS_APP_BEACON_DIVISORS */

#define PARAM_ID_LEN 16u
#define TABLE_CHUNK 200u
#define RAW_CHUNK 64u
#define US_PER_S 1000000u
#define OUT_RATE_MAX_HZ 1000.0f
/* Slowest positive output rate: one measurement per 1000 s. Below it the period
 * 1e6 / rate [us] would leave uint64_t (1e-20 Hz: 1e26 us), a float-to-integer
 * conversion with undefined behaviour that disabled the limit. */
#define OUT_RATE_MIN_HZ 0.001f
#define AVG_MAX 50.0f
#define MNT_MAX_DEG 180.0f       /* roll, yaw */
#define MNT_PITCH_MAX_DEG 90.0f  /* ZYX Euler pitch */
#define BCN_ID_MAX 255.0f        /* beacon ids 1..255 (0: the one-beacon path's) */
/* Longest surveyed baseline: the pair must fit the field of view at useful
 * heights, so anything near a kilometre is a typing error (cm for m). */
#define BCN_BASE_MAX_M 1000.0f
/* A char array, not pointers: read-only data with no relocations, so the app has no
 * writable static at all (tests/fw/test_dialect.py checks the symbols). */
static const char k_param_names[ORVS_APP_P_COUNT][PARAM_ID_LEN + 1u] = {
    "ORVS_ESTIMATOR", "ORVS_PLAN", "ORVS_OUT_RATE", "ORVS_AVG", "ORVS_LT_EN", "ORVS_RAW_EN",
    "ORVS_MNT_ROLL", "ORVS_MNT_PITCH", "ORVS_MNT_YAW", "ORVS_LT_TAN",
    "ORVS_BCN_N", "ORVS_BCN1_ID", "ORVS_BCN1_HZ", "ORVS_BCN2_ID", "ORVS_BCN2_HZ",
    "ORVS_BCN3_ID", "ORVS_BCN3_HZ", "ORVS_BCN4_ID", "ORVS_BCN4_HZ", "ORVS_BCN_TOL",
    "ORVS_BCN_BASE_M", "ORVS_LT_BCN",
};

/* Table entry k's parameters: ORVS_BCN1_ID + 2k (id), + 2k + 1 (frequency). */
#define BCN_ID_PARAM(k) ((unsigned)ORVS_APP_P_BCN1_ID + 2u * (unsigned)(k))
#define BCN_HZ_PARAM(k) ((unsigned)ORVS_APP_P_BCN1_HZ + 2u * (unsigned)(k))
_Static_assert(ORVS_APP_P_BCN4_HZ == ORVS_APP_P_BCN1_ID + 2 * ORVS_MB_MAX - 1,
               "one id and one frequency parameter per table entry");

/* ---- output ------------------------------------------------------------ */

static void send_msg(orvs_app_t *app)
{
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(buf, &app->tx_msg);
    if (app->io != NULL && app->io->write != NULL) {
        app->io->write(app->io->ctx, buf, len);
    }
}

static void send_param(orvs_app_t *app, unsigned i)
{
    char id[PARAM_ID_LEN];
    memset(id, 0, sizeof id);
    /* param_id is 16 chars, NUL-terminated only when shorter: mavgen copies all 16 */
    memcpy(id, k_param_names[i], strlen(k_param_names[i]));
    mavlink_msg_param_value_pack_status(app->sysid, app->compid, &app->tx_status, &app->tx_msg,
                                        id, app->params[i], MAV_PARAM_TYPE_REAL32,
                                        (uint16_t)ORVS_APP_P_COUNT, (uint16_t)i);
    send_msg(app);
}

static void send_table_ack(orvs_app_t *app, uint32_t offset, uint32_t crc, uint8_t result)
{
    mavlink_msg_orvs_table_ack_pack_status(app->sysid, app->compid, &app->tx_status,
                                           &app->tx_msg, offset, app->upload.table_id, crc,
                                           result);
    send_msg(app);
}

/* ---- parameters -------------------------------------------------------- */

static int is_int_in(float v, float lo, float hi)
{
    /* NaN fails every comparison, so it is refused here too */
    if (!(v >= lo && v <= hi)) {
        return 0;
    }
    return (float)(int32_t)v == v;
}

/* Stage the beacon table of the parameters into cfg: entries 1..n (n = v for
 * ORVS_BCN_N), every entry beyond n cleared so the core's table is canonical. */
static void table_from_params(const orvs_app_t *app, float n, orvs_config_t *cfg)
{
    orvs_beacon_table_t *t = &cfg->beacons;
    memset(t, 0, sizeof *t);
    t->n = (uint8_t)n;
    for (unsigned k = 0; k < t->n && k < ORVS_MB_MAX; k++) {
        t->id[k] = (uint8_t)app->params[BCN_ID_PARAM(k)];
        t->freq_hz[k] = app->params[BCN_HZ_PARAM(k)];
    }
    t->tol = app->params[ORVS_APP_P_BCN_TOL];
}

/* A staged entry's frequency or the tolerance is range-checked as the core checks
 * a table (orvs_config_check; its limits have one home, the core): a one-entry
 * table of it must pass. Relations between entries (distinct ids, resolvable
 * frequencies) are checked when ORVS_BCN_N switches the whole table. */
static int entry_valid(const orvs_app_t *app, unsigned i, float v)
{
    if (!isfinite(v)) {
        return 0;
    }
    orvs_config_t cfg = app->cfg;
    cfg.plan = (uint8_t)ORVS_PLAN_SIMULTANEOUS; /* what a table needs, checked at the switch */
    cfg.estimator = (uint8_t)ORVS_EST_LOCKIN;
    orvs_beacon_table_t *t = &cfg.beacons;
    memset(t, 0, sizeof *t);
    t->n = 1;
    t->id[0] = 1;
    t->freq_hz[0] = i == ORVS_APP_P_BCN_TOL ? app->params[ORVS_APP_P_BCN1_HZ] : v;
    t->tol = i == ORVS_APP_P_BCN_TOL ? v : app->params[ORVS_APP_P_BCN_TOL];
    return orvs_config_check(&cfg) == ORVS_CFG_OK;
}

static int param_valid(const orvs_app_t *app, unsigned i, float v)
{
    switch (i) {
    case ORVS_APP_P_ESTIMATOR: return is_int_in(v, 0.0f, (float)(ORVS_EST_COUNT - 1));
    case ORVS_APP_P_PLAN: return is_int_in(v, 0.0f, (float)(ORVS_PLAN_COUNT - 1));
    case ORVS_APP_P_OUT_RATE: /* 0 = every measurement, else a rate the period can hold */
        return v == 0.0f || (v >= OUT_RATE_MIN_HZ && v <= OUT_RATE_MAX_HZ);
    case ORVS_APP_P_AVG: return is_int_in(v, 1.0f, AVG_MAX);
    case ORVS_APP_P_LT_EN:
    case ORVS_APP_P_RAW_EN:
    case ORVS_APP_P_LT_TAN: return is_int_in(v, 0.0f, 1.0f);
    case ORVS_APP_P_MNT_ROLL:
    case ORVS_APP_P_MNT_YAW: return v >= -MNT_MAX_DEG && v <= MNT_MAX_DEG;
    case ORVS_APP_P_MNT_PITCH: return v >= -MNT_PITCH_MAX_DEG && v <= MNT_PITCH_MAX_DEG;
    case ORVS_APP_P_BCN_N:
    case ORVS_APP_P_LT_BCN: return is_int_in(v, 0.0f, (float)ORVS_MB_MAX);
    case ORVS_APP_P_BCN1_ID:
    case ORVS_APP_P_BCN2_ID:
    case ORVS_APP_P_BCN3_ID:
    case ORVS_APP_P_BCN4_ID: return is_int_in(v, 1.0f, BCN_ID_MAX);
    case ORVS_APP_P_BCN1_HZ:
    case ORVS_APP_P_BCN2_HZ:
    case ORVS_APP_P_BCN3_HZ:
    case ORVS_APP_P_BCN4_HZ:
    case ORVS_APP_P_BCN_TOL: return entry_valid(app, i, v);
    case ORVS_APP_P_BCN_BASE_M: return v >= 0.0f && v <= BCN_BASE_MAX_M;
    default: return 0;
    }
}

/* Re-initialise the core after a configuration change, keeping the counters
 * and the output sequence so the stream stays continuous. */
static void core_restart(orvs_app_t *app)
{
    uint32_t frames = app->core.frames, seq = app->core.out_seq, bad = app->core.bad_frames;
    int32_t table_error = app->core.table_error;
    orvs_state_init(&app->cfg, &app->core);
    app->core.frames = frames;
    app->core.out_seq = seq;
    app->core.bad_frames = bad;
    app->core.table_error = table_error;
}

/* Apply parameter i = v. 0 ok, -2 out of range (nothing changed). */
static int param_apply(orvs_app_t *app, unsigned i, float v)
{
    if (!param_valid(app, i, v)) {
        return -2;
    }
    orvs_config_t cfg = app->cfg;
    switch (i) {
    case ORVS_APP_P_ESTIMATOR: cfg.estimator = (uint8_t)v; break;
    case ORVS_APP_P_PLAN: cfg.plan = (uint8_t)v; break;
    case ORVS_APP_P_AVG: cfg.windows_averaged = (uint8_t)v; break;
    /* the staged entries become the core's table, whole, or not at all */
    case ORVS_APP_P_BCN_N: table_from_params(app, v, &cfg); break;
    default: break;
    }
    if (memcmp(&cfg, &app->cfg, sizeof cfg) != 0) {
        if (orvs_config_check(&cfg) != 0) {
            return -2;
        }
        app->cfg = cfg;
        core_restart(app);
    }
    if (i == ORVS_APP_P_OUT_RATE) {
        app->next_out_us = 0; /* restart the decimation schedule at the next measurement */
    }
    app->params[i] = v;
    if (i == ORVS_APP_P_MNT_ROLL || i == ORVS_APP_P_MNT_PITCH || i == ORVS_APP_P_MNT_YAW) {
        orvs_los_mount_rpy_deg(app->params[ORVS_APP_P_MNT_ROLL], app->params[ORVS_APP_P_MNT_PITCH],
                               app->params[ORVS_APP_P_MNT_YAW], app->r_bs);
    }
    return 0;
}

static int param_find(const char *id, size_t maxlen)
{
    for (unsigned i = 0; i < ORVS_APP_P_COUNT; i++) {
        size_t n = strlen(k_param_names[i]);
        if (n <= maxlen && memcmp(id, k_param_names[i], n) == 0 && (n == maxlen || id[n] == '\0')) {
            return (int)i;
        }
    }
    return -1;
}

const char *orvs_app_param_name(unsigned i)
{
    return i < ORVS_APP_P_COUNT ? k_param_names[i] : NULL;
}

int orvs_app_param_set(orvs_app_t *app, const char *name, float value)
{
    int i = param_find(name, strlen(name));
    if (i < 0) {
        return -1;
    }
    return param_apply(app, (unsigned)i, value);
}

/* ---- calibration table -------------------------------------------------- */

static uint32_t rd_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* Size a table claims in its header, 0 if buf does not start like a table. */
static uint32_t table_claimed_size(const uint8_t *buf, uint32_t len)
{
    if (len < ORVS_CAL_HEADER_SIZE || memcmp(buf, ORVS_CAL_MAGIC, 4) != 0) {
        return 0;
    }
    uint32_t nx = (uint32_t)buf[8] | ((uint32_t)buf[9] << 8);
    uint32_t ny = (uint32_t)buf[10] | ((uint32_t)buf[11] << 8);
    if (nx > ORVS_CAL_MAX_N || ny > ORVS_CAL_MAX_N) {
        return 0;
    }
    return ORVS_CAL_HEADER_SIZE + 8u * nx * ny + 4u;
}

static uint8_t table_result(int rc)
{
    switch (rc) {
    case ORVS_CAL_OK: return ORVS_TABLE_RESULT_COMMITTED;
    case ORVS_CAL_E_CRC: return ORVS_TABLE_RESULT_ERR_CRC;
    case ORVS_CAL_E_FOV: return ORVS_TABLE_RESULT_ERR_FOV;
    case ORVS_CAL_E_SIZE: return ORVS_TABLE_RESULT_ERR_SIZE;
    default: return ORVS_TABLE_RESULT_ERR_FORMAT;
    }
}

static void load_stored(orvs_app_t *app, const uint8_t *stored, uint32_t len)
{
    app->table_state = ORVS_TABLE_NONE;
    if (stored == NULL || len < 4u) {
        return;
    }
    static const uint8_t erased[4] = {0xFF, 0xFF, 0xFF, 0xFF};
    if (memcmp(stored, erased, 4) == 0) {
        return; /* an erased flash sector: no table, not a corrupt one */
    }
    /* The port may pass the whole sector: use the size the header claims. */
    uint32_t claimed = table_claimed_size(stored, len);
    if (claimed != 0u && claimed <= len) {
        len = claimed;
    }
    int rc = ORVS_CAL_E_SIZE; /* larger than this build's table buffer */
    if (len <= ORVS_APP_TABLE_CAP) {
        memcpy(app->table_buf, stored, len);
        rc = orvs_caltable_load(app->table_buf, len, &app->cfg, &app->table);
        if (rc == ORVS_CAL_OK) {
            app->table_valid = 1;
            app->table_len = len;
            app->table_state = ORVS_TABLE_OK;
            return;
        }
    }
    /* the core then reports TABLE_CORRUPT with UNCALIBRATED in every measurement */
    app->core.table_error = rc;
    app->table_state = ORVS_TABLE_REFUSED;
    app->sticky_status |= ORVS_ST_TABLE_CORRUPT;
}

static int for_us(const orvs_app_t *app, uint8_t sys, uint8_t comp)
{
    return (sys == 0u || sys == app->sysid) && (comp == 0u || comp == app->compid);
}

static void refuse(orvs_app_t *app)
{
    app->n.rx_refused++;
}

static void on_table_begin(orvs_app_t *app, const mavlink_message_t *msg)
{
    mavlink_orvs_table_begin_t b;
    mavlink_msg_orvs_table_begin_decode(msg, &b);
    if (!for_us(app, b.target_system, b.target_component)) {
        app->n.rx_ignored++;
        return;
    }
    memset(&app->upload, 0, sizeof app->upload);
    app->upload.table_id = b.table_id;
    if (b.size < ORVS_CAL_HEADER_SIZE + 4u || b.size > ORVS_APP_TABLE_CAP) {
        refuse(app);
        send_table_ack(app, 0, 0, ORVS_TABLE_RESULT_ERR_SIZE);
        return;
    }
    app->upload.active = 1;
    app->upload.size = b.size;
    app->upload.crc = b.crc;
    app->upload.src_sys = msg->sysid;
    app->upload.src_comp = msg->compid;
    send_table_ack(app, 0, 0, ORVS_TABLE_RESULT_OK);
}

/* The whole table is in upload_buf: check, validate, store, then use it. */
static void table_commit(orvs_app_t *app)
{
    orvs_app_upload_t *u = &app->upload;
    u->active = 0;
    uint32_t body_crc = orvs_crc32(app->upload_buf, u->size - 4u);
    if (body_crc != rd_u32(app->upload_buf + u->size - 4u) || body_crc != u->crc) {
        refuse(app);
        send_table_ack(app, u->size, 0, ORVS_TABLE_RESULT_ERR_CRC);
        return;
    }
    orvs_caltable_t t;
    int rc = orvs_caltable_load(app->upload_buf, u->size, &app->cfg, &t);
    if (rc != ORVS_CAL_OK) {
        refuse(app);
        send_table_ack(app, u->size, 0, table_result(rc));
        return;
    }
    if (app->io == NULL || app->io->table_store == NULL ||
        app->io->table_store(app->io->ctx, app->upload_buf, u->size) != 0) {
        refuse(app);
        send_table_ack(app, u->size, 0, ORVS_TABLE_RESULT_ERR_STORE);
        return;
    }
    memcpy(app->table_buf, app->upload_buf, u->size);
    app->table_len = u->size;
    /* validated above on identical bytes, so this cannot fail */
    app->table_valid = orvs_caltable_load(app->table_buf, u->size, &app->cfg, &app->table) ==
                       ORVS_CAL_OK;
    app->table_state = app->table_valid ? ORVS_TABLE_OK : ORVS_TABLE_REFUSED;
    app->sticky_status &= ~(uint32_t)ORVS_ST_TABLE_CORRUPT;
    app->core.table_error = 0;
    app->n.tables_committed++;
    send_table_ack(app, u->size, body_crc, ORVS_TABLE_RESULT_COMMITTED);
}

static void on_table_data(orvs_app_t *app, const mavlink_message_t *msg)
{
    mavlink_orvs_table_data_t d;
    mavlink_msg_orvs_table_data_decode(msg, &d);
    if (!for_us(app, d.target_system, d.target_component)) {
        app->n.rx_ignored++;
        return;
    }
    orvs_app_upload_t *u = &app->upload;
    /* Only the system/component that opened the upload may write into it: a
     * second ground station's chunks would otherwise splice into the table. A new
     * BEGIN (from anyone) takes the upload over. */
    if (!u->active || msg->sysid != u->src_sys || msg->compid != u->src_comp) {
        refuse(app);
        send_table_ack(app, 0, 0, ORVS_TABLE_RESULT_ERR_NO_UPLOAD);
        return;
    }
    if (d.offset != u->next_offset) {
        refuse(app);
        send_table_ack(app, u->next_offset, 0, ORVS_TABLE_RESULT_ERR_SEQUENCE);
        return;
    }
    if (d.len == 0u || d.len > TABLE_CHUNK || d.len > u->size - u->next_offset) {
        refuse(app);
        send_table_ack(app, u->next_offset, 0, ORVS_TABLE_RESULT_ERR_SIZE);
        return;
    }
    memcpy(app->upload_buf + u->next_offset, d.data, d.len);
    u->next_offset += d.len;
    if (u->next_offset < u->size) {
        send_table_ack(app, u->next_offset, 0, ORVS_TABLE_RESULT_OK);
    } else {
        table_commit(app);
    }
}

static void on_table_read(orvs_app_t *app, const mavlink_message_t *msg)
{
    mavlink_orvs_table_read_t r;
    mavlink_msg_orvs_table_read_decode(msg, &r);
    if (!for_us(app, r.target_system, r.target_component)) {
        app->n.rx_ignored++;
        return;
    }
    uint32_t len = 0;
    uint8_t data[TABLE_CHUNK];
    memset(data, 0, sizeof data);
    if (app->table_valid && r.offset < app->table_len) {
        len = app->table_len - r.offset;
        if (len > r.len) {
            len = r.len;
        }
        if (len > TABLE_CHUNK) {
            len = TABLE_CHUNK;
        }
        memcpy(data, app->table_buf + r.offset, len);
    }
    mavlink_msg_orvs_table_data_pack_status(app->sysid, app->compid, &app->tx_status,
                                            &app->tx_msg, msg->sysid, msg->compid, r.offset,
                                            (uint8_t)len, data);
    send_msg(app);
}

/* ---- input -------------------------------------------------------------- */

static void on_param_set(orvs_app_t *app, const mavlink_message_t *msg)
{
    mavlink_param_set_t s;
    mavlink_msg_param_set_decode(msg, &s);
    if (!for_us(app, s.target_system, s.target_component)) {
        app->n.rx_ignored++;
        return;
    }
    int i = param_find(s.param_id, PARAM_ID_LEN);
    if (i < 0) {
        refuse(app); /* unknown name: the protocol says no answer */
        return;
    }
    if (param_apply(app, (unsigned)i, s.param_value) != 0) {
        refuse(app); /* answered with the unchanged value */
    }
    send_param(app, (unsigned)i);
}

static void on_param_read(orvs_app_t *app, const mavlink_message_t *msg)
{
    mavlink_param_request_read_t r;
    mavlink_msg_param_request_read_decode(msg, &r);
    if (!for_us(app, r.target_system, r.target_component)) {
        app->n.rx_ignored++;
        return;
    }
    int i = r.param_index >= 0 ? (r.param_index < (int)ORVS_APP_P_COUNT ? r.param_index : -1)
                               : param_find(r.param_id, PARAM_ID_LEN);
    if (i < 0) {
        refuse(app);
        return;
    }
    send_param(app, (unsigned)i);
}

static void handle(orvs_app_t *app, const mavlink_message_t *msg)
{
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST: {
        mavlink_param_request_list_t r;
        mavlink_msg_param_request_list_decode(msg, &r);
        if (!for_us(app, r.target_system, r.target_component)) {
            app->n.rx_ignored++;
            return;
        }
        for (unsigned i = 0; i < ORVS_APP_P_COUNT; i++) {
            send_param(app, i);
        }
        return;
    }
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ: on_param_read(app, msg); return;
    case MAVLINK_MSG_ID_PARAM_SET: on_param_set(app, msg); return;
    case MAVLINK_MSG_ID_ORVS_TABLE_BEGIN: on_table_begin(app, msg); return;
    case MAVLINK_MSG_ID_ORVS_TABLE_DATA: on_table_data(app, msg); return;
    case MAVLINK_MSG_ID_ORVS_TABLE_READ: on_table_read(app, msg); return;
    default: app->n.rx_ignored++; return;
    }
}

void orvs_app_on_rx(orvs_app_t *app, const uint8_t *buf, uint16_t len)
{
    for (uint16_t k = 0; k < len; k++) {
        /* the parser zeroes its parse_error count after each byte, reporting it in
         * the r_mavlink_status copy's packet_rx_drop_count */
        mavlink_status_t rs;
        memset(&rs, 0, sizeof rs);
        uint8_t r = mavlink_frame_char_buffer(&app->rx_msg, &app->rx_status, buf[k], NULL, &rs);
        app->n.rx_parse_errors += rs.packet_rx_drop_count;
        if (r == MAVLINK_FRAMING_OK && (app->rx_msg.incompat_flags & MAVLINK_IFLAG_SIGNED)) {
            /* Signed MAVLink 2 frames are refused, not trusted: the sensor holds no
             * signing key, and with no key mavgen's parser accepts any signature.
             * Counted as refused (bad_mavlink), never handled. */
            app->n.rx_signed_refused++;
            app->n.rx_refused++;
        } else if (r == MAVLINK_FRAMING_OK) {
            app->n.rx_packets++;
            handle(app, &app->rx_msg);
        } else if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE) {
            app->n.rx_crc_errors++; /* includes ids of other dialects: CRC extra unknown */
        }
    }
    app->n.bad_mavlink = app->n.rx_crc_errors + app->n.rx_parse_errors + app->n.rx_refused;
}

/* ---- frames and measurements -------------------------------------------- */

static void send_measurement(orvs_app_t *app, const orvs_measurement_t *m)
{
    mavlink_orvs_measurement_t w;
    memset(&w, 0, sizeof w);
    w.time_usec = m->t_us;
    w.seq = m->seq;
    w.status = m->status;
    memcpy(w.amp, m->amp, sizeof w.amp);
    w.xm = m->xm;
    w.ym = m->ym;
    w.angle_x = m->angle_x;
    w.angle_y = m->angle_y;
    w.snr_x = m->snr_x;
    w.snr_y = m->snr_y;
    w.sigma_x = m->sigma_x;
    w.sigma_y = m->sigma_y;
    w.freq_hz = m->freq_hz;
    w.xy_skew_us = m->xy_skew_us;
    w.n_samples = m->n_samples;
    w.stage_x = m->stage_x;
    w.stage_y = m->stage_y;
    w.estimator = m->estimator;
    w.plan = m->plan;
    w.windows = m->windows;
    w.beacon_id = m->beacon_id; /* dialect 2 extension: the table's id, 0 on the one-beacon path */
    mavlink_msg_orvs_measurement_encode_status(app->sysid, app->compid, &app->tx_status,
                                               &app->tx_msg, &w);
    send_msg(app);
    app->n.measurements++;
}

static uint8_t lt_mode(const orvs_app_t *app)
{
    return app->params[ORVS_APP_P_LT_TAN] > 0.5f ? ORVS_LT_TANGENT : ORVS_LT_RADIANS;
}

static int meas_valid(const orvs_measurement_t *m)
{
    return m != NULL && (m->status & ORVS_ST_INVALID_MASK) == 0u;
}

/* The body-frame unit direction of a measurement under the mounting: the
 * autopilots' tangents (orvs_los_landing_target, x = v_By / v_Bz, y = -v_Bx / v_Bz)
 * give v_B ~ (-y, x, 1). 0, or -1 when not below the body. */
static int body_unit(const orvs_app_t *app, const orvs_measurement_t *m, float v[3])
{
    float x, y;
    if (orvs_los_landing_target(app->r_bs, m->angle_x, m->angle_y, ORVS_LT_TANGENT, &x, &y) != 0) {
        return -1;
    }
    float n = sqrtf(x * x + y * y + 1.0f);
    v[0] = -y / n;
    v[1] = x / n;
    v[2] = 1.0f / n;
    return 0;
}

/* LANDING_TARGET angles of a body-frame direction v_B. orvs_los_landing_target maps
 * the sensor's boresight (angles 0, 0: u_S = (0, 0, 1)) through a matrix whose
 * third column is v_B, so the one mapping and its representability check serve a
 * direction the app formed itself (the pair's midpoint). */
static int lt_of_body(const orvs_app_t *app, const float v[3], float *lx, float *ly)
{
    const float m[9] = {0.0f, 0.0f, v[0], 0.0f, 0.0f, v[1], 0.0f, 0.0f, v[2]};
    return orvs_los_landing_target(m, 0.0f, 0.0f, lt_mode(app), lx, ly);
}

static void pack_landing_target(orvs_app_t *app, uint64_t t_us, float lx, float ly, float dist)
{
    static const float q_identity[4] = {1.0f, 0.0f, 0.0f, 0.0f};
    /* MAV_FRAME_BODY_FRD, position_valid 0 (angles, not a position): ArduPilot then
     * ignores x/y/z/q and uses distance as the slant range along the line of sight;
     * PX4 reads only angle_x/angle_y/size (orvs_fw/README.md "Autopilot setup"). */
    mavlink_msg_landing_target_pack_status(app->sysid, app->compid, &app->tx_status,
                                           &app->tx_msg, t_us, 0, MAV_FRAME_BODY_FRD, lx, ly,
                                           dist, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, q_identity,
                                           LANDING_TARGET_TYPE_LIGHT_BEACON, 0);
    send_msg(app);
}

/* The one-beacon path, and a table beacon sent alone: its direction, distance
 * dist (0 = unknown). */
static void send_landing_target(orvs_app_t *app, const orvs_measurement_t *m, float dist)
{
    float lx, ly;
    if (orvs_los_landing_target(app->r_bs, m->angle_x, m->angle_y, lt_mode(app), &lx, &ly) != 0) {
        app->n.lt_unrepresentable++;
        return;
    }
    pack_landing_target(app, m->t_us, lx, ly, dist);
}

/* The output's measurement of table entry k (matched by id), NULL if none. */
static const orvs_measurement_t *of_entry(const orvs_app_t *app, int n, unsigned k)
{
    if (k >= app->cfg.beacons.n) {
        return NULL;
    }
    for (int j = 0; j < n; j++) {
        if (app->meas[j].beacon_id == app->cfg.beacons.id[k]) {
            return &app->meas[j];
        }
    }
    return NULL;
}

/* One LANDING_TARGET per output of a beacon table (one target for the autopilot,
 * never one per beacon: ArduPilot and PX4 each track a single target).
 *   - The pair (entries 1 and 2) both valid with ORVS_BCN_BASE_M > 0: distance d
 *     to the pair's midpoint from their separation (orvs_los_pair_distance).
 *   - ORVS_LT_BCN 0: the pair's midpoint direction (the normalised bisector of the
 *     two body-frame directions), distance d; nothing when either is not valid
 *     (sending the one left would move the target by half the baseline).
 *   - ORVS_LT_BCN k: entry k's direction whenever it is valid; distance to it,
 *     sqrt(d^2 + (baseline/2)^2), when k is 1 or 2 and the pair is valid, else 0. */
static void send_landing_target_table(orvs_app_t *app, int n)
{
    const orvs_measurement_t *p0 = of_entry(app, n, 0), *p1 = of_entry(app, n, 1);
    const float base = app->params[ORVS_APP_P_BCN_BASE_M];
    const int pair = meas_valid(p0) && meas_valid(p1);
    float d = 0.0f;
    if (pair && base > 0.0f) {
        d = orvs_los_pair_distance(p0->angle_x, p0->angle_y, p1->angle_x, p1->angle_y, base);
    }
    unsigned which = (unsigned)app->params[ORVS_APP_P_LT_BCN];
    if (which == 0u && app->cfg.beacons.n < 2u) {
        which = 1u; /* a one-entry table has no pair: its beacon */
    }
    if (which == 0u) {
        float v0[3], v1[3], lx, ly;
        if (!pair) {
            app->n.lt_no_target++;
            return;
        }
        if (body_unit(app, p0, v0) != 0 || body_unit(app, p1, v1) != 0) {
            app->n.lt_unrepresentable++;
            return;
        }
        const float mid[3] = {v0[0] + v1[0], v0[1] + v1[1], v0[2] + v1[2]};
        if (lt_of_body(app, mid, &lx, &ly) != 0) {
            app->n.lt_unrepresentable++;
            return;
        }
        pack_landing_target(app, p0->t_us, lx, ly, d);
        return;
    }
    const orvs_measurement_t *m = of_entry(app, n, which - 1u);
    if (!meas_valid(m)) {
        app->n.lt_no_target++;
        return;
    }
    float dist = 0.0f;
    if (which <= 2u && d > 0.0f) {
        dist = sqrtf(d * d + 0.25f * base * base); /* on the bisector plane: exact */
    }
    send_landing_target(app, m, dist);
}

/* The frame's samples in chunks of evenly spaced samples (a chunk never spans a
 * gap between segments), at most RAW_CHUNK each. */
static void send_raw(orvs_app_t *app, const orvs_frame_t *f)
{
    uint16_t n = f->n <= ORVS_MAX_SAMPLES ? f->n : (uint16_t)ORVS_MAX_SAMPLES;
    uint16_t i = 0;
    while (i < n) {
        uint16_t values[RAW_CHUNK];
        uint8_t channels[RAW_CHUNK];
        memset(values, 0, sizeof values);
        memset(channels, 0, sizeof channels);
        uint32_t period = (i + 1u < n) ? f->s[i + 1u].t_ns - f->s[i].t_ns : 0u;
        uint16_t c = 0;
        while (c < RAW_CHUNK && i + c < n) {
            if (c >= 1u && f->s[i + c].t_ns - f->s[i + c - 1u].t_ns != period) {
                break;
            }
            values[c] = f->s[i + c].value;
            channels[c] = f->s[i + c].channel;
            c++;
        }
        if (c == 1u) {
            period = 0u;
        }
        mavlink_msg_orvs_raw_samples_pack_status(app->sysid, app->compid, &app->tx_status,
                                                 &app->tx_msg, f->t0_us, f->seq, f->s[i].t_ns,
                                                 period, i, n, (uint8_t)c, values, channels);
        send_msg(app);
        i = (uint16_t)(i + c);
    }
}

/* ORVS_OUT_RATE: a fixed schedule in measurement time, so jitter in the frame
 * times does not change the long-run output rate. */
static int out_due(orvs_app_t *app, uint64_t t_us)
{
    float rate = app->params[ORVS_APP_P_OUT_RATE];
    if (!(rate >= OUT_RATE_MIN_HZ)) {
        return 1; /* 0: every measurement (param_valid admits nothing else below the minimum) */
    }
    uint64_t period = (uint64_t)((float)US_PER_S / rate); /* <= 1e9 us: representable */
    if (period == 0u) {
        return 1;
    }
    if (app->next_out_us == 0u || t_us + period < app->next_out_us) {
        app->next_out_us = t_us; /* first measurement, or time went backwards */
    }
    if (t_us < app->next_out_us) {
        return 0;
    }
    app->next_out_us += period;
    if (app->next_out_us <= t_us) {
        app->next_out_us = t_us + period; /* a gap in the input: restart the schedule */
    }
    return 1;
}

/* One output: its measurements and LANDING_TARGET. Not inlined into
 * orvs_app_on_frame, so its message buffers are not on the stack while the core
 * runs (orvs_app_on_frame -> orvs_process_frame_beacons is the image's deepest
 * chain: `make arm` prints it). */
__attribute__((noinline)) static void send_output(orvs_app_t *app, int n)
{
    for (int k = 0; k < n; k++) {
        app->meas[k].status |= app->sticky_status;
    }
    /* ORVS_OUT_RATE limits outputs, so each beacon gets up to that rate and the
     * measurements of one output (the pair LANDING_TARGET needs) go together */
    if (!out_due(app, app->meas[0].t_us)) {
        return;
    }
    app->rate_meas++;
    for (int k = 0; k < n; k++) {
        send_measurement(app, &app->meas[k]);
    }
    if (app->params[ORVS_APP_P_LT_EN] <= 0.5f) {
        return;
    }
    if (app->cfg.beacons.n == 0u) {
        if (meas_valid(&app->meas[0])) {
            send_landing_target(app, &app->meas[0], 0.0f); /* one beacon: no distance */
        }
    } else {
        send_landing_target_table(app, n);
    }
}

void orvs_app_on_frame(orvs_app_t *app, const orvs_frame_t *f)
{
    app->n.frames++;
    if (f->flags & ORVS_FRAME_OVERRUN) {
        app->n.overruns++;
    }
    if (app->rate_frames == 0u) {
        app->first_frame_us = f->t0_us;
    }
    app->rate_frames++;
    app->last_frame_us = f->t0_us;
    if (app->params[ORVS_APP_P_RAW_EN] > 0.5f) {
        send_raw(app, f);
    }
    /* one measurement per beacon of the table (one, id 0, without a table), all of
     * the same frames: an output */
    int n = orvs_process_frame_beacons(&app->cfg, app->table_valid ? &app->table : NULL,
                                       &app->core, f, app->meas);
    if (n <= 0) {
        return;
    }
    if (n > ORVS_MB_MAX) {
        n = ORVS_MB_MAX;
    }
    send_output(app, n);
}
/* ---- periodic ------------------------------------------------------------ */

void orvs_app_send_status(orvs_app_t *app, uint64_t now_us)
{
    mavlink_orvs_status_t s;
    memset(&s, 0, sizeof s);
    s.time_usec = now_us;
    s.fw_version = ORVS_APP_FW_VERSION;
    s.table_id = app->table_valid ? app->table.table_id : 0u;
    s.table_crc = app->table_valid ? app->table.crc : 0u;
    s.frames = app->n.frames;
    s.measurements = app->n.measurements;
    s.overruns = app->n.overruns;
    s.bad_frames = app->n.bad_frames + app->core.bad_frames;
    s.bad_mavlink = app->n.bad_mavlink;
    s.status = app->sticky_status | (app->table_valid ? 0u : (uint32_t)ORVS_ST_UNCALIBRATED);
    /* rates over the frames seen since the last report, in frame time */
    if (app->rate_frames >= 2u && app->last_frame_us > app->first_frame_us) {
        float dt = (float)(app->last_frame_us - app->first_frame_us) * 1e-6f;
        s.frame_rate_hz = (float)(app->rate_frames - 1u) / dt;
        s.meas_rate_hz = s.frame_rate_hz * (float)app->rate_meas / (float)app->rate_frames;
    }
    s.load = app->load_percent;
    s.estimator = app->cfg.estimator;
    s.plan = app->cfg.plan;
    s.table_state = app->table_state;
    mavlink_msg_orvs_status_encode_status(app->sysid, app->compid, &app->tx_status, &app->tx_msg,
                                          &s);
    send_msg(app);
}

void orvs_app_tick(orvs_app_t *app, uint64_t now_us)
{
    app->last_now_us = now_us;
    if (app->next_hb_us != 0u && now_us < app->next_hb_us &&
        app->next_hb_us - now_us <= (uint64_t)US_PER_S) {
        return;
    }
    mavlink_msg_heartbeat_pack_status(app->sysid, app->compid, &app->tx_status, &app->tx_msg,
                                      MAV_TYPE_GENERIC, MAV_AUTOPILOT_INVALID, 0, 0,
                                      MAV_STATE_ACTIVE);
    send_msg(app);
    orvs_app_send_status(app, now_us);
    app->rate_frames = 0;
    app->rate_meas = 0;
    app->next_hb_us = now_us + US_PER_S;
}

void orvs_app_send_text(orvs_app_t *app, uint8_t severity, const char *text)
{
    char t[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN];
    memset(t, 0, sizeof t);
    size_t n = strlen(text);
    memcpy(t, text, n < sizeof t ? n : sizeof t);
    /* on the link's own status: the next sequence number, like every other packet */
    mavlink_msg_statustext_pack_status(app->sysid, app->compid, &app->tx_status, &app->tx_msg,
                                       severity, t, 0, 0);
    send_msg(app);
}

/* ---- setup --------------------------------------------------------------- */

void orvs_app_init(orvs_app_t *app, const orvs_app_io_t *io, const uint8_t *stored_table,
                   uint32_t stored_len)
{
    memset(app, 0, sizeof *app);
    app->io = io;
    app->sysid = 1;
    app->compid = MAV_COMP_ID_PERIPHERAL;
    orvs_config_default(&app->cfg);
    orvs_state_init(&app->cfg, &app->core);
    app->params[ORVS_APP_P_ESTIMATOR] = (float)app->cfg.estimator;
    app->params[ORVS_APP_P_PLAN] = (float)app->cfg.plan;
    app->params[ORVS_APP_P_OUT_RATE] = 0.0f;
    app->params[ORVS_APP_P_AVG] = (float)app->cfg.windows_averaged;
    app->params[ORVS_APP_P_LT_EN] = 1.0f;
    app->params[ORVS_APP_P_RAW_EN] = 0.0f;
    app->params[ORVS_APP_P_MNT_ROLL] = 0.0f; /* default mounting: looking down, sensor x forward */
    app->params[ORVS_APP_P_MNT_PITCH] = 0.0f;
    app->params[ORVS_APP_P_MNT_YAW] = 0.0f;
    app->params[ORVS_APP_P_LT_TAN] = 0.0f;
    /* the beacon table: the core's default (n = 0, the one-beacon path, its
     * tolerance the board's) and its entries staged at ids 1..4 and the board's
     * frequency plan at the core plan's conversion period */
    const orvs_beacon_table_t *bt = &app->cfg.beacons;
    app->params[ORVS_APP_P_BCN_N] = (float)bt->n;
    for (unsigned k = 0; k < ORVS_MB_MAX; k++) {
        app->params[BCN_ID_PARAM(k)] = (float)(k + 1u);
    }
    app->params[ORVS_APP_P_BCN_TOL] = bt->tol;
    orvs_app_beacon_defaults(app, 0u);
    app->params[ORVS_APP_P_BCN_BASE_M] = 0.0f;
    app->params[ORVS_APP_P_LT_BCN] = 0.0f;
    orvs_los_mount_rpy_deg(0.0f, 0.0f, 0.0f, app->r_bs);
    load_stored(app, stored_table, stored_len);
}

void orvs_app_beacon_defaults(orvs_app_t *app, uint32_t conv_period_ns)
{
    static const uint32_t divisors[] = ORVS_APP_BEACON_DIVISORS;
    _Static_assert(sizeof divisors / sizeof divisors[0] == ORVS_MB_MAX,
                   "one divisor per beacon-table entry");
    /* the simultaneous plan's round-robin: its channels and, unless the port says
     * otherwise, its conversion period */
    orvs_config_t cfg = app->cfg;
    cfg.plan = (uint8_t)ORVS_PLAN_SIMULTANEOUS;
    cfg.beacons.n = 0u;
    orvs_plan_state_t ps;
    orvs_segment_t seg;
    orvs_plan_init(&ps);
    orvs_plan_begin(&cfg, &ps, &seg);
    uint32_t period = conv_period_ns != 0u ? conv_period_ns : seg.period_ns;
    for (unsigned k = 0; k < ORVS_MB_MAX; k++) {
        /* fs_ch / M = 1e9 / (period x channels x M); the product is < 2^32 */
        app->params[BCN_HZ_PARAM(k)] = 1e9f / (float)(period * seg.nch * divisors[k]);
    }
}

void orvs_app_plan_begin(orvs_app_t *app, orvs_segment_t *seg)
{
    orvs_plan_begin(&app->cfg, &app->core.plan, seg);
}

int orvs_app_plan_next(orvs_app_t *app, const orvs_frame_t *f, orvs_segment_t *seg)
{
    return orvs_plan_next(&app->cfg, &app->core.plan, f, seg);
}

void orvs_app_frame_acquired(orvs_app_t *app, const orvs_frame_t *f)
{
    orvs_frame_acquired(&app->cfg, &app->core, f);
}

void orvs_app_count_bad_frame(orvs_app_t *app)
{
    app->n.bad_frames++;
}

void orvs_app_count_overrun(orvs_app_t *app)
{
    app->n.overruns++;
}
