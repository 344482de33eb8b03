/*
 * The trace's periodic samples as an event of the native wake (cosim/iss/_wake.c, one of
 * its sources; cosim/sync/sampling.py): at each tick the wake reaches, the sample is
 * recorded by the Python callback (Recorder.sample: the firmware variables read from
 * guest memory, which nothing has changed since the tick, because the core slept), and
 * the next tick is planned with a sequence drawn as CycleScheduler.reschedule draws it.
 *
 * As PeriodicSampler._fire does, the ticks before the next thing planned (the horizon the
 * wake passes: no code runs before it, so memory stays as it is) are recorded by the same
 * call, and the event goes to the last tick short of the horizon. Plain shared library
 * loaded with ctypes. Integer cycles; no wall clock.
 */
#include <stdint.h>

#define ST_SOURCE_NOTHING (-1)      /* _wake.c's source results */
#define ST_SOURCE_FIRED_STOP (-3)

/* Records `ticks` samples from `cycle` on, one period apart: 0, or nonzero: it raised. */
typedef int32_t (*st_sample_fn)(uint64_t cycle, uint64_t ticks);

/* Mirrored by SampleTickRecord in sampling.py. */
typedef struct {
    uint64_t next_cycle, next_sequence;  /* the next tick's event */
    uint64_t period_cycles;
    uint64_t draws;                      /* always 0: ticks draw only while the core sleeps */
    uint32_t owned, failed;              /* lent to the wake; the callback raised */
    uint32_t hold, reserved;             /* record the ticks up to the horizon at once */
    st_sample_fn sample;
} st_sampler;

uint64_t st_sizeof_sampler(void) { return sizeof(st_sampler); }

/* PeriodicSampler._fire for a tick the wake reached with the core asleep. */
int32_t st_fire(void *record, uint64_t cycle, uint64_t *sequence_counter, uint64_t horizon)
{
    st_sampler *s = record;
    uint64_t period = s->period_cycles, ticks = 1;
    if (s->hold && horizon > cycle && horizon - cycle >= 2 * period)
        ticks = (horizon - cycle) / period;
    int32_t status = s->sample(cycle, ticks);
    s->next_cycle = cycle + ticks * period;
    s->next_sequence = (*sequence_counter)++;
    if (status != 0) {
        s->failed = 1;
        return ST_SOURCE_FIRED_STOP;
    }
    return ST_SOURCE_NOTHING;
}
