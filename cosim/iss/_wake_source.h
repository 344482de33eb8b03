/*
 * What a native event source of the wake (cosim/iss/_wake.c) implements: the function
 * that fires its event in its turn, and what that function returns. Included by the wake
 * and by every module whose event it can fire (cosim/sync/_fastregs.c's timer compare and
 * UART frame end, _sampletick.c's trace samples, _zohturn.c's servo mark).
 */
#ifndef COSIM_WAKE_SOURCE_H
#define COSIM_WAKE_SOURCE_H

#include <stdint.h>

/* A fire's result: the exception it pends (>= 0), or one of these. */
enum {
    SOURCE_NOTHING = -1,     /* fired, pends nothing */
    SOURCE_NOT_FIRED = -2,   /* not fired, nothing touched: Python fires it */
    SOURCE_FIRED_STOP = -3   /* fired, and Python must look now (its callback raised) */
};

/* Fires the event at `cycle` (record: the module's own), drawing what the scheduler would
   from *sequence_counter; `horizon`: the earliest cycle anything else is planned at (no
   code runs before it but what an exception pended in this turn runs). */
typedef int32_t (*source_fire_fn)(void *record, uint64_t cycle, uint64_t *sequence_counter,
                                  uint64_t horizon);

#endif
