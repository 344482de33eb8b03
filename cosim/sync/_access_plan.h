/* cosim: the exact cycle of a peripheral access inside a translated block, from the
 * block's candidate loads or stores (how each address is formed from the registers at
 * the block's start, and the cycles before it). Included by _fastio.c, _fastgpio.c and
 * _timedwrite.c; the candidates come from cosim/sync/access_plans.py, by the rules of
 * cosim/iss/access_locator.py. */
#ifndef COSIM_ACCESS_PLAN_H
#define COSIM_ACCESS_PLAN_H

#include <stdint.h>
#include <string.h>

#define ACCESS_MAX_CANDIDATES 8  /* access_plans.MAX_CANDIDATES */
#define ACCESS_PLAN_SLOTS 1024   /* a plan table's slots, a power of two */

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

/* A block's plan for one direction, kept in an open-addressing table of
 * ACCESS_PLAN_SLOTS (calloc'd by its owner). */
typedef struct {
    uint32_t block_address, block_size, is_write, count;  /* count 0: slot empty */
    uint32_t block_cycles, it_block, usable, reserved;    /* usable 0: Python decides */
    access_candidate candidates[ACCESS_MAX_CANDIDATES];
} access_plan;

/* Asks Python for a block's plan, which it stores with access_set_plan; 0 on success. */
typedef int (*access_plan_fn)(uint32_t block_address, uint32_t block_size, uint32_t is_write);

static inline void access_forget_plans(access_plan *plans)
{
    memset(plans, 0, ACCESS_PLAN_SLOTS * sizeof(access_plan));
}

static inline access_plan *access_find_plan(access_plan *plans, uint32_t address,
                                            uint32_t size, uint32_t is_write, int create)
{
    uint64_t key = ((uint64_t)address << 17) ^ ((uint64_t)size << 1) ^ is_write;
    uint32_t hash = (uint32_t)((key * 0x9E3779B97F4A7C15ull) >> 40) & (ACCESS_PLAN_SLOTS - 1);
    for (uint32_t probe = 0; probe < ACCESS_PLAN_SLOTS; probe++) {
        access_plan *plan = &plans[(hash + probe) & (ACCESS_PLAN_SLOTS - 1)];
        if (plan->count == 0)
            return create ? plan : NULL;
        if (plan->block_address == address && plan->block_size == size &&
            plan->is_write == is_write)
            return plan;
    }
    if (!create)
        return NULL;
    access_forget_plans(plans);  /* full: start again; plans are pure functions of the code */
    return &plans[hash];
}

/* Store a block's plan: `count` candidates (at most ACCESS_MAX_CANDIDATES; more, or
 * usable 0, leaves the block to Python). */
static inline void access_set_plan(access_plan *plans, uint32_t block_address,
                                   uint32_t block_size, uint32_t is_write,
                                   uint32_t block_cycles, uint32_t it_block, uint32_t usable,
                                   uint32_t count, const access_candidate *candidates)
{
    access_plan *plan = access_find_plan(plans, block_address, block_size, is_write, 1);
    plan->block_address = block_address;
    plan->block_size = block_size;
    plan->is_write = is_write;
    plan->block_cycles = block_cycles;
    plan->it_block = it_block;
    plan->usable = usable && count <= ACCESS_MAX_CANDIDATES;
    uint32_t kept = count <= ACCESS_MAX_CANDIDATES ? count : 0;
    memcpy(plan->candidates, candidates, kept * sizeof(access_candidate));
    plan->count = kept + 1;  /* stored as count + 1, so 0 means empty */
}

/* The exact cycle of an access inside the block charged last (its address and size; the
 * clock at clock_cycles includes the whole block), asking `ask` for the block's plan when
 * the table has none; -1 when only stop-and-replay can time it. */
static inline int64_t access_cycle_in_block(access_plan *plans, access_plan_fn ask,
                                            uint32_t block_address, uint32_t block_size,
                                            uint64_t clock_cycles, uint32_t address,
                                            uint32_t is_write, uint32_t value,
                                            access_reg_read_fn read, void *uc)
{
    if (block_size == 0)
        return -1;
    access_plan *plan = access_find_plan(plans, block_address, block_size, is_write, 0);
    if (plan == NULL) {
        if (ask(block_address, block_size, is_write) != 0)
            return -1;
        plan = access_find_plan(plans, block_address, block_size, is_write, 0);
        if (plan == NULL)
            return -1;
    }
    if (!plan->usable)
        return -1;
    return access_cycle(plan->candidates, plan->count - 1, (int)plan->it_block,
                        clock_cycles - plan->block_cycles, address, is_write, value, read, uc);
}

#endif
