/*
 * Timed register writes timed in C, applied in Python (cosim/sync/timed_writes.py).
 *
 * A store to a timed register (a DAC's DR) must take effect at the exact cycle of the
 * storing instruction. cosim/iss/mmio_access.py finds it from the registers: the
 * block's candidate stores whose address and value match the access, the one match's
 * cost prefix added to the block's start. Here the same rule runs in C, from each
 * block's candidates (a "plan" Python hands over once per block), and Python is called
 * once with the cycle and the value to apply the write, instead of the MMIO callback,
 * the decoding and the register reads. An access the registers cannot time (no single
 * match outside an IT block), a replay, a sub-word store and every other register go
 * to the Python callback unchanged, which then stops and replays as before.
 * Times are integer CPU cycles; no wall clock is read.
 */
#include <stddef.h>
#include <stdint.h>

#include "_access_plan.h"

#define TW_MAX_CANDIDATES 8
#define TW_PLAN_SLOTS 64            /* power of two */
#define TW_MAX_REGISTERS 8
#define TW_WORDS_PER_PAGE 1024

typedef int (*reg_read_fn)(void *uc, int regid, void *value);
typedef uint64_t (*py_read_fn)(void *uc, uint64_t offset, unsigned size, void *user);
typedef void (*py_write_fn)(void *uc, uint64_t offset, unsigned size, uint64_t value,
                            void *user);
/* Stores the plan of a block with tw_set_plan; 0 on success. */
typedef int (*plan_fn)(uint32_t block_address, uint32_t block_size);
/* Applies the write of value to the page's word at offset at cycle. */
typedef void (*apply_fn)(uint64_t offset, uint64_t value, uint64_t cycle);
/* The same in C (cosim/sync/_zohturn.c's DAC store): 0 applied, else apply_fn applies it. */
typedef int (*native_apply_fn)(void *state, uint64_t offset, uint64_t value, uint64_t cycle);

typedef access_candidate tw_candidate;

typedef struct {
    uint32_t block_address, block_size, count, usable;  /* count 0: empty; else n + 1 */
    uint32_t block_cycles, it_block, reserved0, reserved1;
    tw_candidate candidates[TW_MAX_CANDIDATES];
} tw_plan;

/* Mirrored field for field by TimedWriteRegion in timed_writes.py. */
typedef struct {
    py_read_fn py_read;                 /* set by RawCallbacks.map_mmio */
    py_write_fn py_write;
    void *uc;
    reg_read_fn reg_read;
    uint64_t *clock_cycles;
    uint32_t *block_address, *block_size;
    plan_fn plan;
    apply_fn apply;
    uint64_t page;                       /* the page's address */
    uint32_t replay_pending, registers;  /* replay_pending: told by MmioAccesses */
    uint32_t offsets[TW_MAX_REGISTERS];  /* the timed words served, offsets in the page */
    uint64_t native_accesses, python_accesses;
    native_apply_fn native_apply[TW_MAX_REGISTERS];  /* per served word, or NULL */
    void *native_state[TW_MAX_REGISTERS];
    uint64_t native_applied;
    tw_plan plans[TW_PLAN_SLOTS];
} tw_region;

uint64_t tw_sizeof_region(void) { return sizeof(tw_region); }
uint64_t tw_sizeof_plan(void) { return sizeof(tw_plan); }

static uint32_t plan_slot(uint32_t address, uint32_t size)
{
    return ((address >> 1) * 2654435761u ^ size) & (TW_PLAN_SLOTS - 1);
}

static tw_plan *find_plan(tw_region *r, uint32_t address, uint32_t size, int for_new)
{
    uint32_t first = plan_slot(address, size);
    for (uint32_t k = 0; k < TW_PLAN_SLOTS; k++) {
        tw_plan *plan = &r->plans[(first + k) & (TW_PLAN_SLOTS - 1)];
        if (plan->count == 0)
            return for_new ? plan : NULL;
        if (plan->block_address == address && plan->block_size == size)
            return plan;
    }
    return NULL;
}

/* Python's answer to a plan request: the block's stores, in order. 0 when kept. */
int tw_set_plan(tw_region *r, uint32_t block_address, uint32_t block_size,
                uint32_t block_cycles, uint32_t it_block, uint32_t usable, uint32_t count,
                const tw_candidate *candidates)
{
    if (count > TW_MAX_CANDIDATES)
        return -1;
    tw_plan *plan = find_plan(r, block_address, block_size, 1);
    if (plan == NULL)
        return -1;                      /* the table is full: Python times the rest */
    plan->block_address = block_address;
    plan->block_size = block_size;
    plan->block_cycles = block_cycles;
    plan->it_block = it_block;
    plan->usable = usable;
    for (uint32_t k = 0; k < count; k++)
        plan->candidates[k] = candidates[k];
    plan->count = count + 1;
    return 0;
}

/* The code changed: every plan goes. */
void tw_forget_plans(tw_region *r)
{
    for (uint32_t k = 0; k < TW_PLAN_SLOTS; k++)
        r->plans[k].count = 0;
}

/* The exact cycle of the store, or -1 when only Python (stop-and-replay) can time it:
 * MmioAccesses._cycle_of_access with AccessLocator.locate's rules. */
static int64_t cycle_of_store(tw_region *r, uint32_t address, uint32_t value)
{
    uint32_t block_size = *r->block_size, block_address = *r->block_address;
    if (block_size == 0)
        return -1;
    tw_plan *plan = find_plan(r, block_address, block_size, 0);
    if (plan == NULL) {
        if (r->plan(block_address, block_size) != 0)
            return -1;
        plan = find_plan(r, block_address, block_size, 0);
        if (plan == NULL)
            return -1;
    }
    if (!plan->usable)
        return -1;
    uint64_t start = *r->clock_cycles - plan->block_cycles;
    return access_cycle(plan->candidates, plan->count - 1, (int)plan->it_block, start, address,
                        1, value, r->reg_read, r->uc);
}

uint64_t tw_mmio_read(void *uc, uint64_t offset, unsigned size, void *user)
{
    tw_region *r = user;
    r->python_accesses++;
    return r->py_read(uc, offset, size, NULL);
}

void tw_mmio_write(void *uc, uint64_t offset, unsigned size, uint64_t value, void *user)
{
    tw_region *r = user;
    if (size == 4 && !r->replay_pending) {
        for (uint32_t k = 0; k < r->registers && k < TW_MAX_REGISTERS; k++) {
            if (r->offsets[k] != offset)
                continue;
            int64_t cycle = cycle_of_store(r, (uint32_t)(r->page + offset), (uint32_t)value);
            if (cycle < 0)
                break;
            r->native_accesses++;
            native_apply_fn native = r->native_apply[k];
            if (native != NULL && native(r->native_state[k], offset, value,
                                         (uint64_t)cycle) == 0) {
                r->native_applied++;
                return;
            }
            r->apply(offset, value, (uint64_t)cycle);
            return;
        }
    }
    r->python_accesses++;
    r->py_write(uc, offset, size, value, NULL);
}
