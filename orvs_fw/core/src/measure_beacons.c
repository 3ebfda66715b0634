/* measure_beacons.c: several beacons through the measurement loop
 * (orvs_process_frame_beacons, measure.h; core/README.md "Several beacons"). */
#include "orvs/measure.h"

#include <string.h>

int orvs_process_frame_beacons(const orvs_config_t *cfg, const orvs_caltable_t *table,
                               orvs_state_t *st, const orvs_frame_t *f,
                               orvs_measurement_t out[ORVS_MB_MAX])
{
    if (cfg->beacons.n == 0u) {
        int k = orvs_process_frame(cfg, table, st, f, &out[0]);
        return k;
    }
    return orvs_process_frame(cfg, table, st, f, &out[0]);  /* the joint loop: in progress */
}
