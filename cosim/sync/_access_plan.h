/* cosim: the exact cycle of a peripheral access inside a translated block, from the
 * block's candidate loads or stores (how each address is formed from the registers at
 * the block's start, and the cycles before it). Included by _fastio.c, _fastgpio.c and
 * _timedwrite.c; the candidates come from cosim/sync/access_plans.py, by the rules of
 * cosim/iss/access_locator.py. */
#ifndef COSIM_ACCESS_PLAN_H
#define COSIM_ACCESS_PLAN_H

#include <stdint.h>

#define ACCESS_MAX_CANDIDATES 8  /* access_plans.MAX_CANDIDATES */

typedef struct {
    int32_t base, index, source, imm;   /* Unicorn register ids, -1 for none */
    uint32_t shift, width_mask, cycles_before, reserved;
} access_candidate;

typedef int (*access_reg_read_fn)(void *uc, int regid, void *value);

static inline int access_reg(access_reg_read_fn read, void *uc, int32_t id, uint32_t *value)
{
    uint64_t wide = 0;
    if (read(uc, id, &wide) != 0)
        return -1;
    *value = (uint32_t)wide;
    return 0;
}

/* The cycle of the access to `address` (a store of `value` when is_write) among the
 * block's `count` candidates, the block having started at cycle `start`; -1 when a
 * register cannot be read or not exactly one candidate matches. Unicorn cannot stop
 * inside an IT block: there an ambiguous access takes the block's start. */
static inline int64_t access_cycle(const access_candidate *candidates, uint32_t count,
                                   int it_block, uint64_t start, uint32_t address,
                                   int is_write, uint32_t value, access_reg_read_fn read,
                                   void *uc)
{
    int64_t found = -1;
    uint32_t matches = 0;
    for (uint32_t k = 0; k < count; k++) {
        const access_candidate *c = &candidates[k];
        uint32_t base, index = 0, source = 0;
        if (access_reg(read, uc, c->base, &base) != 0)
            return -1;
        if (c->index >= 0 && access_reg(read, uc, c->index, &index) != 0)
            return -1;
        uint32_t effective = base + (uint32_t)c->imm + (c->index >= 0 ? index << c->shift : 0);
        if (effective != address)
            continue;
        if (is_write && c->source >= 0) {
            if (access_reg(read, uc, c->source, &source) != 0)
                return -1;
            if ((source & c->width_mask) != (value & c->width_mask))
                continue;
        }
        matches++;
        found = (int64_t)(start + c->cycles_before);
    }
    if (matches == 1)
        return found;
    return it_block ? (int64_t)start : -1;
}

#endif
