/*
 * The trace's periodic samples as an event of the native wake (cosim/iss/_wake.c, one of
 * its sources; cosim/sync/sampling.py): at each tick the wake reaches, the sample is
 * recorded by the Python callback (Recorder.sample: the firmware variables read from
 * guest memory, which nothing has changed since the tick, because the core slept), and
 * the next tick is planned with a sequence drawn as CycleScheduler.reschedule draws it.
 *
 * As PeriodicSampler._fire does, a tick that finds nothing planned for two periods or
 * more (the horizon the wake passes) holds the ticks up to the last one short of it, and
 * the event goes to that last tick: firmware memory cannot change before the horizon but
 * by code that an interrupt pended in this same turn runs, and the held ticks are recorded
 * later, with memory as it is then (at the next tick, or by Python when the wake hands the
 * sampler back, from the range left here), exactly as Python records them. Plain shared
 * library loaded with ctypes. Integer cycles; no wall clock.
 */
#include <stdint.h>

#include "../iss/_wake_source.h"

#define ST_NONE UINT64_MAX

/* Records the `held` ticks from `held_from` on (one period apart), then the sample at
   `cycle`: 0, or nonzero: it raised. */
typedef int32_t (*st_sample_fn)(uint64_t held_from, uint64_t held, uint64_t cycle);

/* Mirrored by SampleTickRecord in sampling.py. */
typedef struct {
    uint64_t next_cycle, next_sequence;  /* the next tick's event */
    uint64_t period_cycles;
    uint64_t draws;                      /* always 0: ticks draw only while the core sleeps */
    uint32_t owned, failed;              /* lent to the wake; the callback raised */
    uint32_t hold, reserved;             /* hold ticks while nothing is planned */
    uint64_t held_from, held_until;      /* ticks held, not recorded yet: ST_NONE, none */
    st_sample_fn sample;
} st_sampler;

uint64_t st_sizeof_sampler(void) { return sizeof(st_sampler); }

/* PeriodicSampler._fire for a tick the wake reached with the core asleep. */
int32_t st_fire(void *record, uint64_t cycle, uint64_t *sequence_counter, uint64_t horizon)
{
    st_sampler *s = record;
    uint64_t period = s->period_cycles, from = s->held_from, held = 0;
    if (from != ST_NONE) {  /* _record_held(cycle) */
        uint64_t end = cycle + 1 < s->held_until ? cycle + 1 : s->held_until;
        if (end > from)
            held = (end - from + period - 1) / period;
        uint64_t after = from + held * period;
        s->held_from = after < s->held_until ? after : ST_NONE;
    }
    if (s->sample(from, held, cycle) != 0) {
        s->failed = 1;  /* the event is gone, as when _fire raises */
        return SOURCE_FIRED_STOP;
    }
    uint64_t next = cycle + period;
    if (s->hold && horizon != ST_NONE && horizon > cycle && horizon - cycle >= 2 * period) {
        uint64_t last = cycle + (horizon - cycle) / period * period;
        s->held_from = next;
        s->held_until = last;
        next = last;
    }
    s->next_cycle = next;
    s->next_sequence = (*sequence_counter)++;
    return SOURCE_NOTHING;
}
