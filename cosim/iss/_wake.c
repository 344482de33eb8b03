/*
 * The native wake (cosim/iss/native_wake.py): a core that sleeps in WFI between the
 * interrupts of a periodic timer, served in C around uc_emu_start without returning to
 * Python.
 *
 * At a WFI, Cpu.run fires the events due, sleeps the clock to the next one, fires the
 * timer's overflow (Timer._on_overflow: the update's cycle logged, the native SR clears
 * applied, UIF set, the line pended, the counter re-anchored, the event rescheduled with
 * a new sequence number), takes the interrupt (fr_take) and runs the handler and the
 * code after it to the next WFI. wake_run does the same, in the same order, for as long
 * as every event due is a served timer's overflow or the native peripheral path's event
 * (cosim.sync.fastio), in the scheduler's order (cycle, priority, sequence), and every
 * run ends at a WFI with nothing for Python. It returns to Python before anything else:
 * a Python event due, `until` reached, an interrupt it cannot take as Python would (two
 * pending, masked, disabled, an exception active), and after any run that stopped for
 * another reason or during which Python changed what the wake relies on (it scheduled an
 * event, pended an exception, wrote a system register or a served timer, or left a
 * conversion start for Python). A run that must be handled in Python is returned
 * untouched (WAKE_RAN); Cpu then does what it does after its own emu_start.
 *
 * What the wake did waits in records until Python looks: the timers' SR, anchor and
 * update log here (BasicTimer.flush_native), the entries in the exception log of the
 * interrupt hook's record (fast_return, whose flush applies them in order with the
 * returns), the sleep cycles here. Plain shared library loaded with ctypes; Unicorn's
 * functions arrive as pointers. Times are integer cycles; no wall clock is read.
 */
#include <stddef.h>
#include <stdint.h>

#include "_fastreturn.h"
#include "_wake_source.h"

typedef int (*emu_start_fn)(void *uc, uint64_t begin, uint64_t until, uint64_t timeout,
                            size_t count);
typedef int (*mem_read_fn)(void *uc, uint64_t address, void *bytes, uint64_t size);
typedef int (*fr_take_fn)(void *uc, const void *config, int32_t group,
                          int32_t active_priority, uint32_t priority_mask, uint32_t prigroup,
                          uint32_t number, uint32_t read_pc, uint32_t return_address,
                          uint32_t handler, uint32_t stkalign, uint32_t *frame_out);
typedef void (*complete_fn)(void *state);

#define WAKE_MAX_TIMERS 4
#define WAKE_NONE UINT64_MAX
#define WFI_INSTRUCTION 0xBF30u
#define TIMER_SR_UIF 0x1u
#define THREAD_PRIORITY 256
#define LOG_ROOM 4  /* log items a step needs: an entry, its return, slack */

enum { WAKE_ASLEEP = 1, WAKE_RAN = 2 };
enum { NATIVE_NONE = -1, NATIVE_DUE = -2 };  /* else a timer's index, or a source's */

/* --- Other modules' native events (sources) -----------------------------------------
   A module that keeps an event of its own in C (cosim/sync/_fastregs.c's timer compare
   and UART frame end, cosim/sync/_sampletick.c's trace samples, cosim/sync/_zohturn.c's
   servo mark) hands it to the wake through one record:
   where its next event's cycle and sequence are (WAKE_NONE: none), the function that
   fires it in its turn, the sequences the module draws while code runs (they are not
   Python's), whether the module still lends it (Python may take it back) and the
   exception it pends. A quiet source wakes no core: it fires in the turn of the event
   that does. Sources are numbered after the timers: SOURCE_INDEX + k. */
#define WAKE_MAX_SOURCES 8
/* Each timer and each source pends one exception of its own at most: room for all. */
#define WAKE_MAX_PENDED (WAKE_MAX_TIMERS + WAKE_MAX_SOURCES)
#define SOURCE_INDEX 16

/* Mirrored field for field by WakeSourceRecord in native_wake.py. */
typedef struct {
    void *record;
    source_fire_fn fire;
    uint64_t *cycle, *sequence;
    uint64_t *draws;
    uint32_t *owned;
    uint32_t quiet;
    int32_t irq;               /* the exception a fire may pend, -1: none */
    uint32_t enabled;          /* as a timer's */
    int32_t group;
    uint32_t handler;
    uint32_t reserved;
} wake_source;

/* Mirrored field for field by WakeTimerRecord in native_wake.py. */
typedef struct {
    uint32_t owned;            /* the wake serves its overflow; Python clears it to take it back */
    uint32_t sr;               /* SR while owned */
    int32_t irq;               /* exception pended at an overflow (DIER.UIE, a line), -1: none */
    uint32_t enabled;          /* that exception is enabled in the NVIC */
    int32_t group;             /* its group priority */
    uint32_t handler;          /* its vector */
    uint64_t period_cycles;    /* (PSC + 1) * (ARR + 1) */
    uint64_t next_cycle, next_sequence;  /* the overflow event (priority 0) */
    uint64_t anchor_cycle;     /* the last overflow's cycle, where the count was 0 */
    uint32_t overflowed;       /* anchor_cycle is newer than the Python timer's */
    uint32_t reserved;
    uint32_t *pending_clear;   /* the SR clears the native peripheral path took, or NULL */
    uint64_t *log_cycles;      /* overflow cycles (BasicTimer.updates), log_cap of them */
    uint64_t log_len, log_cap;
} wake_timer;

/* Mirrored field for field by WakeState in native_wake.py. */
typedef struct {
    void *uc;
    emu_start_fn emu_start;
    reg_read_fn reg_read;
    mem_read_fn mem_read;
    fr_take_fn fr_take;
    const void *frame_config;
    fast_return *fr;           /* the interrupt hook's record and exception log */
    /* the cycle clock's ClockState fields */
    uint64_t *cycles, *deadline;
    uint32_t *block_address, *block_size, *pending_penalty, *stop_reason, *stop_requested;
    /* the scheduler */
    uint64_t *sequence_counter;
    uint64_t head_cycle;     /* earliest Python event; WAKE_NONE */
    int64_t head_priority;   /* signed: the plant's lookahead events come first, at -1 */
    uint64_t head_sequence;
    /* the native peripheral path's own event (priority 0), or NULLs */
    uint64_t *due_cycle, *due_sequence;
    uint32_t *due_pending;     /* a start Python must schedule */
    void *due_state;
    complete_fn complete_due;
    /* the run */
    uint64_t until_cycles;     /* WAKE_NONE: none */
    uint32_t no_until;         /* emu_start's until when there is none */
    uint32_t sleep_pc;         /* in and out: the address after the WFI */
    uint32_t priority_mask, prigroup, stkalign, pc_id;
    uint32_t wfi_known;        /* an address known to hold a WFI; 0: none */
    uint32_t timer_count;
    wake_timer timers[WAKE_MAX_TIMERS];
    /* out */
    uint32_t outcome, run_status, run_pc, pended_count;
    uint32_t pended[WAKE_MAX_PENDED];  /* pended here, not taken: Python pends them */
    uint64_t run_target;       /* the deadline of the run returned (WAKE_RAN) */
    uint64_t sleep_cycles;     /* for the clock's sleep_cycles */
    uint64_t wakes;            /* interrupts taken here */
    uint32_t frame_out;
    uint32_t fold;             /* nothing observes exceptions: a step's log may be folded */
    uint32_t source_count;
    uint32_t declined;         /* out: a source left its event to Python (not fired) */
    wake_source sources[WAKE_MAX_SOURCES];
} wake_state;

uint64_t wake_sizeof_state(void) { return sizeof(wake_state); }
uint64_t wake_sizeof_timer(void) { return sizeof(wake_timer); }
uint64_t wake_sizeof_source(void) { return sizeof(wake_source); }

/* (c1, p1, s1) before (c2, p2, s2): the scheduler's order. */
static int before(uint64_t c1, int64_t p1, uint64_t s1, uint64_t c2, int64_t p2, uint64_t s2)
{
    if (c1 != c2)
        return c1 < c2;
    if (p1 != p2)
        return p1 < p2;
    return s1 < s2;
}

/* The earliest event native code serves (a timer's index, NATIVE_DUE or NATIVE_NONE). */
static int earliest_native(const wake_state *w, uint64_t *cycle, uint64_t *sequence)
{
    int found = NATIVE_NONE;
    uint64_t c = WAKE_NONE, q = WAKE_NONE;
    if (w->due_cycle != NULL && *w->due_cycle != WAKE_NONE) {
        c = *w->due_cycle;
        q = *w->due_sequence;
        found = NATIVE_DUE;
    }
    for (uint32_t k = 0; k < w->timer_count; k++) {
        const wake_timer *t = &w->timers[k];
        if (found == NATIVE_NONE || before(t->next_cycle, 0, t->next_sequence, c, 0, q)) {
            c = t->next_cycle;
            q = t->next_sequence;
            found = (int)k;
        }
    }
    for (uint32_t k = 0; k < w->source_count; k++) {
        const wake_source *s = &w->sources[k];
        if (*s->cycle != WAKE_NONE &&
            (found == NATIVE_NONE || before(*s->cycle, 0, *s->sequence, c, 0, q))) {
            c = *s->cycle;
            q = *s->sequence;
            found = SOURCE_INDEX + (int)k;
        }
    }
    *cycle = c;
    *sequence = q;
    return found;
}

/* Nothing Python must see first, and the records as the wake left them. */
static int state_ok(const wake_state *w)
{
    const fast_return *f = w->fr;
    if (!f->enabled || !f->nothing_pending || *f->stop_flags != 0 ||
        f->returned_count + LOG_ROOM > FAST_MAX_RETURNED)
        return 0;
    if (w->due_pending != NULL && *w->due_pending)
        return 0;
    for (uint32_t k = 0; k < w->timer_count; k++)
        if (!w->timers[k].owned || w->timers[k].log_len == w->timers[k].log_cap)
            return 0;
    for (uint32_t k = 0; k < w->source_count; k++)
        if (!*w->sources[k].owned)
            return 0;
    return 1;
}

/* Fire source k's event in its turn: 1 to go on, 0 to return to Python (unfired, or
   fired and asking for Python). */
static int fire_source(wake_state *w, uint32_t k)
{
    wake_source *s = &w->sources[k];
    uint32_t n = 0;
    while (n < w->pended_count && w->pended[n] != (uint32_t)s->irq)
        n++;
    if (s->irq >= 0 && n == w->pended_count && n == WAKE_MAX_PENDED)
        return 0;  /* no room to note its pend: Python fires it */
    uint64_t horizon = w->head_cycle < w->until_cycles ? w->head_cycle : w->until_cycles;
    if (w->due_cycle != NULL && *w->due_cycle < horizon)
        horizon = *w->due_cycle;
    for (uint32_t j = 0; j < w->timer_count; j++)
        if (w->timers[j].next_cycle < horizon)
            horizon = w->timers[j].next_cycle;
    for (uint32_t j = 0; j < w->source_count; j++)
        if (j != k && *w->sources[j].cycle < horizon)
            horizon = *w->sources[j].cycle;
    int32_t result = s->fire(s->record, *s->cycle, w->sequence_counter, horizon);
    if (result == SOURCE_NOT_FIRED)
        w->declined = 1;
    if (result == SOURCE_NOT_FIRED || result == SOURCE_FIRED_STOP)
        return 0;
    if (result >= 0 && n == w->pended_count && n < WAKE_MAX_PENDED)
        w->pended[w->pended_count++] = (uint32_t)result;
    return 1;
}

static uint64_t source_draws(const wake_state *w)
{
    uint64_t draws = 0;
    for (uint32_t k = 0; k < w->source_count; k++)
        draws += *w->sources[k].draws;
    return draws;
}

/* BasicTimer._on_overflow for an owned timer at its event's cycle. */
static void fire_timer(wake_state *w, wake_timer *t)
{
    uint64_t cycle = t->next_cycle;
    t->log_cycles[t->log_len++] = cycle;
    if (t->pending_clear != NULL && *t->pending_clear) {
        t->sr &= ~*t->pending_clear;
        *t->pending_clear = 0;
    }
    t->sr |= TIMER_SR_UIF;
    if (t->irq >= 0) {
        uint32_t k = 0;
        while (k < w->pended_count && w->pended[k] != (uint32_t)t->irq)
            k++;
        if (k == w->pended_count && k < WAKE_MAX_PENDED)  /* a set: twice is once */
            w->pended[w->pended_count++] = (uint32_t)t->irq;
    }
    t->anchor_cycle = cycle;
    t->overflowed = 1;
    t->next_cycle = cycle + t->period_cycles;
    t->next_sequence = (*w->sequence_counter)++;
}

/* Cpu._take_exceptions for the one exception the timers pended, asleep: 1 when its
   handler runs now (*handler), 0 when Python must decide (it stays in `pended`). */
static int take(wake_state *w, uint32_t *handler)
{
    if (w->pended_count != 1 || w->fr->active_count != 0)
        return 0;
    const wake_timer *t = NULL;
    for (uint32_t k = 0; k < w->timer_count; k++)
        if (w->timers[k].irq == (int32_t)w->pended[0])
            t = &w->timers[k];
    uint32_t found = t != NULL, enabled = 0, handler_address = 0;
    int32_t group = 0;
    if (t != NULL) {
        enabled = t->enabled, group = t->group, handler_address = t->handler;
    } else {  /* a source's exception */
        for (uint32_t k = 0; k < w->source_count; k++)
            if (w->sources[k].irq == (int32_t)w->pended[0]) {
                const wake_source *s = &w->sources[k];
                enabled = s->enabled, group = s->group, handler_address = s->handler;
                found = 1;
            }
    }
    if (!found || !enabled)
        return 0;
    uint32_t number = w->pended[0];
    if (w->fr_take(w->uc, w->frame_config, group, THREAD_PRIORITY, w->priority_mask,
                   w->prigroup, number, 0, w->sleep_pc, handler_address, w->stkalign,
                   &w->frame_out) != 0)
        return 0;  /* masked (Python's wake test), or a stacking fault Python reports */
    fast_return *f = w->fr;
    f->returned[f->returned_count] = number | FAST_ENTERED;
    f->returned_cycles[f->returned_count] = *w->cycles;  /* an observer's view: before */
    f->returned_count++;
    f->active_count++;
    *w->cycles += f->entry_cycles;
    w->pended_count = 0;
    w->wakes++;
    *handler = handler_address & ~1u;
    return 1;
}

/* Asleep at sleep_pc: fire what is due, sleep to the next event, take the interrupt.
   1 with *handler to run, 0 to return to Python asleep. */
static int sleep_until_taken(wake_state *w, uint32_t *handler)
{
    for (;;) {
        if (__atomic_load_n(w->stop_requested, __ATOMIC_RELAXED) || !state_ok(w))
            return 0;
        uint64_t now = *w->cycles;
        if (w->until_cycles != WAKE_NONE && now >= w->until_cycles)
            return 0;
        for (;;) {
            uint64_t c, q;
            int next = earliest_native(w, &c, &q);
            if (w->head_cycle <= now &&
                (next == NATIVE_NONE ||
                 before(w->head_cycle, w->head_priority, w->head_sequence, c, 0, q)))
                return 0;  /* a Python event's turn: Python fires it and what follows */
            if (next == NATIVE_NONE || c > now)
                break;
            if (next == NATIVE_DUE)
                w->complete_due(w->due_state);
            else if (next >= SOURCE_INDEX) {
                if (!fire_source(w, (uint32_t)(next - SOURCE_INDEX)))
                    return 0;
            } else if (w->timers[next].log_len == w->timers[next].log_cap)
                return 0;
            else
                fire_timer(w, &w->timers[next]);
        }
        if (w->pended_count)
            return take(w, handler);
        /* What wakes the core: a timer's overflow or a Python event (the native path's
           event pends nothing, and a sleeping core sleeps past it). */
        uint64_t target = WAKE_NONE;
        for (uint32_t k = 0; k < w->timer_count; k++)
            if (w->timers[k].next_cycle < target)
                target = w->timers[k].next_cycle;
        for (uint32_t k = 0; k < w->source_count; k++)
            if (!w->sources[k].quiet && *w->sources[k].cycle < target)
                target = *w->sources[k].cycle;
        if (target == WAKE_NONE || w->head_cycle <= target ||
            (w->until_cycles != WAKE_NONE && target >= w->until_cycles))
            return 0;  /* Python sleeps to it */
        w->sleep_cycles += target - now;
        *w->cycles = target;
    }
}

/* executed_wfi: the instruction before pc is a WFI inside the block charged last. */
static int at_wfi(wake_state *w, uint32_t pc)
{
    uint32_t start = *w->block_address, size = *w->block_size;
    if (size == 0 || pc < 2 || pc - 2 < start || pc - 2 >= start + size)
        return 0;
    if (w->wfi_known == pc - 2)
        return 1;
    uint16_t instruction = 0;
    if (w->mem_read(w->uc, pc - 2, &instruction, 2) != 0 || instruction != WFI_INSTRUCTION)
        return 0;
    w->wfi_known = pc - 2;
    return 1;
}

/* Run from `pc` towards the next event; 1 when it ended asleep at a WFI with nothing
   for Python (sleep_pc set), else 0 with nothing touched after emu_start. */
static int run_to_wfi(wake_state *w, uint32_t pc)
{
    uint64_t target = w->head_cycle, c, q;
    if (earliest_native(w, &c, &q) != NATIVE_NONE && c < target)
        target = c;
    if (w->until_cycles < target)
        target = w->until_cycles;
    *w->deadline = target;
    uint64_t sequence = *w->sequence_counter, lent_draws = source_draws(w);
    uint64_t due = w->due_cycle != NULL ? *w->due_cycle : WAKE_NONE;
    w->run_pc = pc;
    w->run_target = target;
    w->run_status = (uint32_t)w->emu_start(w->uc, pc | 1u, w->no_until, 0, 0);
    if (w->run_status != 0 || *w->stop_reason != 0)
        return 0;
    uint64_t now_pc = 0;
    if (w->reg_read(w->uc, (int)w->pc_id, &now_pc) != 0 || !at_wfi(w, (uint32_t)now_pc) ||
        *w->pending_penalty != 0 || !state_ok(w))
        return 0;
    /* Nobody scheduled or handed an event over: the one draw allowed is a conversion
       start of the native path ending in C (an event it keeps itself). */
    uint64_t drawn = *w->sequence_counter - sequence - (source_draws(w) - lent_draws);
    uint64_t due_now = w->due_cycle != NULL ? *w->due_cycle : WAKE_NONE;
    if (due != WAKE_NONE ? (due_now != due || drawn != 0)
                         : (drawn != 0 && (drawn != 1 || due_now == WAKE_NONE ||
                                           *w->due_sequence != sequence)))
        return 0;
    /* An entry and its return with nothing between leave the active list as it was
       (with an observer, Python replays the log to it at the cycles logged). */
    fast_return *f = w->fr;
    if (w->fold && f->active_count == 0 && f->returned_count == 2 && (f->returned[0] & FAST_ENTERED) &&
        f->returned[1] == (f->returned[0] & ~FAST_ENTERED)) {
        f->returned_count = 0;
        f->folded_cycles += f->entry_cycles + f->return_cycles;
    }
    w->sleep_pc = (uint32_t)now_pc;
    return 1;
}

/* Serve wakes from sleep at sleep_pc until something needs Python: WAKE_ASLEEP (asleep
   at sleep_pc, `pended` to pend) or WAKE_RAN (the run from run_pc to run_target ended
   with run_status and needs Python's handling). */
uint32_t wake_run(wake_state *w)
{
    w->pended_count = 0;
    w->declined = 0;
    for (;;) {
        uint32_t handler = 0;
        if (!sleep_until_taken(w, &handler))
            return w->outcome = WAKE_ASLEEP;
        if (!run_to_wfi(w, handler))
            return w->outcome = WAKE_RAN;
    }
}
