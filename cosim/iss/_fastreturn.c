/*
 * Exception return inside Unicorn's interrupt hook, in C (cosim/iss/fast_return.py).
 *
 * The common return of a handler (nothing pending, so no tail-chain; no sleep-on-exit,
 * no debugger, no exact stop planned) is what Cpu._return_in_hook does: resolve the
 * branch's taken penalty against the return address (while profiling, into the profile
 * record of the block that ended with the branch), pop the frame with
 * _frames.c's fr_return, charge the return's cycles. The exception leaving the active
 * list waits in ``returned`` until Python applies it (before any Python code that could
 * look, and after the run), with the cycle count an exception observer would have read
 * then. Everything else calls the Python hook as before.
 */
#include <stddef.h>
#include <stdint.h>

typedef int (*reg_read_fn)(void *uc, int regid, void *value);
typedef int (*fr_return_fn)(void *uc, const void *config, uint32_t exc_return,
                            uint32_t *frame_out);
typedef void (*python_hook_fn)(void *uc, uint32_t number, void *user);

#define FAST_MAX_RETURNED 16
#define EXC_RETURN_BASE 0xFFFFFFE0u
#define INTNO_SVC 2u
#define INTNO_BKPT 7u
#define INTNO_EXCEPTION_EXIT 8u

/* The cycle clock's block_profile (_cycleclock.c). */
typedef struct {
    uint64_t executions;
    uint64_t taken_penalty_cycles;
} profile_counts;

/* Mirrored field for field by FastReturnState in fast_return.py. */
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
    uint32_t active_count;     /* len(active) as Python last knew it, minus our returns */
    uint32_t return_cycles;
    uint32_t valid_count;
    uint32_t valid_returns[8];
    uint32_t returned_count;
    uint32_t returned[FAST_MAX_RETURNED];
    uint32_t frame_out, reserved;
    uint64_t served;
    /* the cycle count an exception observer would have seen at each return */
    uint64_t returned_cycles[FAST_MAX_RETURNED];
    profile_counts **pending_profile; /* the clock's: whose record a penalty goes to */
    uint32_t profiling;               /* Python: the clock counts blocks */
    uint32_t reserved2;
} fast_return;

uint64_t fast_return_sizeof(void) { return sizeof(fast_return); }

static int try_return(void *uc, uint32_t number, fast_return *f)
{
    if (!f->enabled || !f->nothing_pending || *f->stop_flags != 0 || f->active_count == 0 ||
        f->returned_count >= FAST_MAX_RETURNED || number == INTNO_SVC || number == INTNO_BKPT)
        return 0;
    uint64_t pc = 0, xpsr = 0;
    if (f->reg_read(uc, f->pc_id, &pc) != 0 || f->reg_read(uc, f->xpsr_id, &xpsr) != 0)
        return 0;
    uint32_t target = (uint32_t)pc;
    if (number != INTNO_EXCEPTION_EXIT && (target & EXC_RETURN_BASE) != EXC_RETURN_BASE)
        return 0;
    uint32_t exc_return = target | 1u;
    int valid = 0;
    for (uint32_t k = 0; k < f->valid_count; k++)
        valid |= f->valid_returns[k] == exc_return;
    uint32_t returning = (uint32_t)xpsr & 0x1FFu;
    if (!valid || returning == 0)
        return 0;  /* Python escalates it as an invalid return */
    /* Pop the frame first: when it fails nothing has changed and Python reports it. */
    if (f->fr_return(uc, f->frame_config, exc_return, &f->frame_out) != 0)
        return 0;
    /* CycleClock.settle at the return address, which lies in no block: the branch that
     * ended the block charged last was taken unless it falls through to there. */
    if (*f->pending_penalty) {
        if ((target & ~1u) != *f->fallthrough_address) {
            *f->clock_cycles += *f->pending_penalty;
            if (f->profiling)
                (*f->pending_profile)->taken_penalty_cycles += *f->pending_penalty;
        }
        *f->pending_penalty = 0;
    }
    f->returned_cycles[f->returned_count] = *f->clock_cycles;
    *f->clock_cycles += f->return_cycles;
    f->returned[f->returned_count++] = returning;
    f->active_count--;
    f->served++;
    return 1;
}

/* Unicorn's UC_HOOK_INTR callback, registered with ``user`` pointing at the record. */
void fast_interrupt_hook(void *uc, uint32_t number, void *user)
{
    fast_return *f = user;
    if (!try_return(uc, number, f))
        f->python(uc, number, NULL);
}
