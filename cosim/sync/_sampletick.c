/*
 * The trace's periodic samples as an event of the native wake (cosim/iss/_wake.c, one of
 * its sources; cosim/sync/sampling.py): at each tick the wake reaches, the sample is
 * recorded by the Python callback (Recorder.sample: the firmware variables read from
 * guest memory, which nothing has changed since the tick, because the core slept), and
 * the next tick is planned with a sequence drawn as CycleScheduler.reschedule draws it.
 * Plain shared library loaded with ctypes. Integer cycles; no wall clock.
 */
#include <stdint.h>

#define ST_SOURCE_NOTHING (-1)      /* _wake.c's source results */
#define ST_SOURCE_FIRED_STOP (-3)

typedef int32_t (*st_sample_fn)(uint64_t cycle);  /* 0, or nonzero: it raised */

/* Mirrored by SampleTickRecord in sampling.py. */
typedef struct {
    uint64_t next_cycle, next_sequence;  /* the next tick's event */
    uint64_t period_cycles;
    uint64_t draws;                      /* always 0: ticks draw only while the core sleeps */
    uint32_t owned, failed;              /* lent to the wake; the callback raised */
    st_sample_fn sample;
} st_sampler;

uint64_t st_sizeof_sampler(void) { return sizeof(st_sampler); }

/* PeriodicSampler._fire for a tick the wake reached with the core asleep. */
int32_t st_fire(void *record, uint64_t cycle, uint64_t *sequence_counter)
{
    st_sampler *s = record;
    int32_t status = s->sample(cycle);
    s->next_cycle = cycle + s->period_cycles;
    s->next_sequence = (*sequence_counter)++;
    if (status != 0) {
        s->failed = 1;
        return ST_SOURCE_FIRED_STOP;
    }
    return ST_SOURCE_NOTHING;
}
