#include "loop_budget.h"
#include "timebase.h"

void orvs_loop_budget_init(orvs_loop_budget_t *lb, uint32_t cycles_per_us, uint32_t period_us)
{
    lb->budget_cycles = period_us * cycles_per_us;
    lb->start = orvs_cycles();
    lb->worst_cycles = 0;
    lb->overruns = 0;
    lb->load_percent = 0.0f;
}

void orvs_loop_budget_start(orvs_loop_budget_t *lb)
{
    lb->start = orvs_cycles();
}

int orvs_loop_budget_end(orvs_loop_budget_t *lb)
{
    uint32_t busy = orvs_cycles() - lb->start;
    if (busy > lb->worst_cycles) lb->worst_cycles = busy;
    float load = 100.0f * (float)busy / (float)lb->budget_cycles;
    lb->load_percent += 0.1f * (load - lb->load_percent);   /* ~10-iteration smoothing */
    if (busy > lb->budget_cycles) {
        lb->overruns++;
        return 1;
    }
    return 0;
}
