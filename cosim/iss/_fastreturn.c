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
 * then (the record and its log are in _fastreturn.h, shared with the native wake).
 * Everything else calls the Python hook as before.
 */
#include <stddef.h>
#include <stdint.h>

#include "_fastreturn.h"

#define EXC_RETURN_BASE 0xFFFFFFE0u
#define INTNO_SVC 2u
#define INTNO_BKPT 7u
#define INTNO_EXCEPTION_EXIT 8u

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
