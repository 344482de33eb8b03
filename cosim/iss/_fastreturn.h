/*
 * The native exception record shared by the interrupt hook (_fastreturn.c) and the
 * native wake (_wake.c); mirrored field for field by FastReturnState in fast_return.py.
 *
 * ``returned`` is the log of what native code did to the exceptions' state and Python
 * has not applied yet, in order: a return (the exception number), or an entry made by
 * the native wake (the number with FAST_ENTERED set). ``returned_cycles`` holds the cycle
 * count an exception observer would have read at each.
 */
#ifndef COSIM_FASTRETURN_H
#define COSIM_FASTRETURN_H

#include <stdint.h>

typedef int (*reg_read_fn)(void *uc, int regid, void *value);
typedef int (*fr_return_fn)(void *uc, const void *config, uint32_t exc_return,
                            uint32_t *frame_out);
typedef void (*python_hook_fn)(void *uc, uint32_t number, void *user);

#define FAST_MAX_RETURNED 256
#define FAST_ENTERED 0x80000000u   /* a log item that is an entry, not a return */

/* The cycle clock's block_profile (_cycleclock.c). */
typedef struct {
    uint64_t executions;
    uint64_t taken_penalty_cycles;
} profile_counts;

typedef struct {
    void *uc;
    reg_read_fn reg_read;
    fr_return_fn fr_return;
    const void *frame_config;
    python_hook_fn python;
    uint64_t *clock_cycles;
    uint32_t *pending_penalty, *fallthrough_address, *stop_flags;
    int32_t pc_id, xpsr_id;
    uint32_t enabled;          /* Python: this run may return natively */
    uint32_t nothing_pending;  /* cleared by every pend */
    uint32_t active_count;     /* how many are active, the log included */
    uint32_t return_cycles;
    uint32_t valid_count;
    uint32_t valid_returns[8];
    uint32_t returned_count;
    uint32_t returned[FAST_MAX_RETURNED];
    uint32_t frame_out, reserved;
    uint64_t served;
    /* the cycle count an exception observer would have seen at each log item */
    uint64_t returned_cycles[FAST_MAX_RETURNED];
    profile_counts **pending_profile; /* the clock's: whose record a penalty goes to */
    uint32_t profiling;               /* Python: the clock counts blocks */
    uint32_t entry_cycles;            /* what an entry charges (for the log's entries) */
    /* exception cycles of entry and return pairs the wake took off the log unapplied
       (nothing observes them, and together they leave the active list as it was) */
    uint64_t folded_cycles;
} fast_return;

#endif
