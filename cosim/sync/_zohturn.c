/*
 * A servo mark's turn in C: the piecewise-linear plant held natively (NativeZohRunner,
 * cosim/sync/native_zoh.py), the servo demodulator's mark (cosim/sync/native_turn.py)
 * and the DAC write that drives the plant's input, for the native wake
 * (cosim/iss/_wake.c) and the C-timed writes (_timedwrite.c).
 *
 * The plant: a ZohSolver's quiet synchronisation (ZohSolver.advance_quiet's native quick
 * path) is the same zoh_step call on the same arrays, so the state, the outputs and the
 * crossings have its bits. Anything else (a crossing, which Python locates from the same
 * start, a mode without a native step, a full log) returns 1 with nothing touched, and
 * Python then does the whole of it. The commits a trace recorder wants are logged as
 * (cycle, every output) until Python folds them in.
 *
 * The mark: ServoDemodulator._on_mark in the same order (the count, the plant synced
 * and sampled, TRACK, PES and STAMP latched, the sample logged, SR, the interrupt to
 * pend, the next mark's cycle). The DAC: Dac's plain DR store (the code, the accepted
 * count, the (cycle, volts) log, the plant's input at the store's cycle).
 *
 * Plain shared library loaded with ctypes. Times are integer cycles; no wall clock.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "../analog/native/zoh_step.h"
#include "../iss/_wake_source.h"

#define ZT_STEP_SLOTS 512   /* power of two: interval lengths kept per mode */
#define SR_MARK 1u
#define SR_OVR 2u
#define CR_EN 1u
#define CR_IE 2u
#define DAC_FULL_SCALE 4095u
#define PES_ONE_TRACK 65536.0

/* Asks Python for the step of interval h_s in mode `mode` (zt_set_step); 0 when given. */
typedef int (*zt_fill_fn)(uint32_t mode, double h_s);

typedef struct {
    uint64_t h_bits;           /* the interval's seconds, as bits; 0: a free slot */
    uint64_t samples;
    const double *stacked;     /* kept alive by Python */
} zt_step;

/* Mirrored by ZohTurnSteps in native_zoh.py: the steps of one discretisation, kept
   across runs (they are a function of the interval alone). */
typedef struct {
    uint64_t step_count;
    zt_step steps[ZT_STEP_SLOTS];
} zt_steps;

/* Mirrored field for field by ZohTurnMode in native_zoh.py: one linear form's tables. */
typedef struct {
    const double *table;       /* the affine event table (zoh_step.h) */
    const double *cd;          /* [C D], p rows */
    int64_t table_len;
    uint32_t usable, index;
    zt_steps *steps;
} zt_mode;

/* Mirrored field for field by ZohTurnPlant in native_zoh.py. */
typedef struct {
    uint32_t n, m, p, ok;      /* ok: C may advance (Python clears it when it must) */
    uint64_t cycles, syncs;
    double clock_hz, time_s;
    double x[ZS_MAX_STATES], u[ZS_MAX_INPUTS], y[ZS_MAX_OUTPUTS];
    uint32_t y_valid;          /* y holds the outputs at the committed instant */
    uint32_t log_on;           /* the trace records every commit */
    zt_mode *mode;             /* the plant's current mode, or NULL */
    zt_fill_fn fill;
    uint64_t *log_cycles;
    double *log_values;        /* p per commit */
    uint64_t log_len, log_cap;
    uint64_t native_syncs;
} zt_plant;

/* Mirrored by TurnDac in native_turn.py; the fields Dac.flush_native folds first. */
typedef struct {
    uint32_t enabled, code, ok, input;
    double reference_V;
    uint64_t accepted;
    uint64_t *log_cycles;
    double *log_volts;
    uint64_t log_len, log_cap;
    zt_plant *plant;
    uint64_t native_writes;
} zt_dac;

/* Mirrored by TurnServo in native_turn.py. */
typedef struct {
    zt_plant *plant;
    uint32_t *words;           /* ServoRegisters.words: CR SR TRACK PES COUNT ... STAMP */
    uint32_t position_output, record;
    int32_t irq;               /* exception number pended at a mark with CR.IE, -1: none */
    uint32_t reserved;
    uint64_t count, period_numerator, period_denominator;
    int64_t track, pes;
    uint64_t *log_cycles;
    double *log_positions;
    int64_t *log_tracks, *log_pes;
    uint64_t log_len, log_cap;
    uint64_t native_marks;
    /* as the native wake's source (cosim/iss/_wake.c's wake_source points here) */
    uint64_t wake_cycle, wake_sequence;  /* the next mark's event */
    uint64_t wake_draws;                 /* sequences drawn while code runs: none */
    uint32_t wake_held, reserved1;       /* 1 while the wake fires the marks */
} zt_servo;

uint64_t zt_sizeof_plant(void) { return sizeof(zt_plant); }
uint64_t zt_sizeof_mode(void) { return sizeof(zt_mode); }
uint64_t zt_sizeof_steps(void) { return sizeof(zt_steps); }
uint64_t zt_sizeof_dac(void) { return sizeof(zt_dac); }
uint64_t zt_sizeof_servo(void) { return sizeof(zt_servo); }

static uint64_t bits_of(double h)
{
    uint64_t bits;
    memcpy(&bits, &h, sizeof bits);
    return bits;
}

static zt_step *find_step(zt_steps *mode, uint64_t bits, int for_new)
{
    uint32_t first = (uint32_t)((bits ^ (bits >> 29)) * 0x9E3779B97F4A7C15ull >> 40);
    for (uint32_t k = 0; k < ZT_STEP_SLOTS; k++) {
        zt_step *step = &mode->steps[(first + k) & (ZT_STEP_SLOTS - 1)];
        /* (acquire: a slot's samples and matrices are written before its key) */
        uint64_t key = __atomic_load_n(&step->h_bits, __ATOMIC_ACQUIRE);
        if (key == 0)
            return for_new ? step : NULL;
        if (key == bits)
            return step;
    }
    return NULL;
}

/* Python's answer to a fill: the samples and matrices of h_s. 0 when kept, -1 when the
   table is full (that interval's syncs then take Python's path). Entries are never
   changed or removed: runs in other threads may be reading them without the GIL (the
   table is shared across runs; Python serialises the writers). */
int zt_set_step(zt_steps *mode, double h_s, uint64_t samples, const double *stacked)
{
    uint64_t bits = bits_of(h_s);
    if (bits == 0 || samples < 1)
        return -1;
    zt_step *step = find_step(mode, bits, 1);
    if (step == NULL)
        return -1;
    if (__atomic_load_n(&step->h_bits, __ATOMIC_ACQUIRE) == bits)
        return 0;  /* (given already) */
    if (mode->step_count >= ZT_STEP_SLOTS / 2)
        return -1;
    step->samples = samples;
    step->stacked = stacked;
    __atomic_store_n(&step->h_bits, bits, __ATOMIC_RELEASE);
    mode->step_count++;
    return 0;
}

/* PlantRunner.advance_to for a quiet interval: 0 committed (or nothing to do: `cycles`
   is not after the committed instant), 1 for Python to do all of it (nothing touched). */
int zt_advance(zt_plant *r, uint64_t cycles)
{
    if (cycles <= r->cycles)
        return 0;
    zt_mode *mode = r->mode;
    if (!r->ok || mode == NULL || !mode->usable || mode->steps == NULL ||
        (r->log_on && r->log_len >= r->log_cap))
        return 1;
    double target_s = (double)cycles / r->clock_hz;
    if (!(r->time_s < target_s))
        return 1;
    double h_s = target_s - r->time_s;
    uint64_t bits = bits_of(h_s);
    zt_step *step = find_step(mode->steps, bits, 0);
    if (step == NULL) {
        if (r->fill == NULL || r->fill(mode->index, h_s) != 0)
            return 1;
        step = find_step(mode->steps, bits, 0);
        if (step == NULL)
            return 1;
    }
    double x_end[ZS_MAX_STATES], y[ZS_MAX_OUTPUTS];
    long n = (long)r->n, m = (long)r->m, p = (long)r->p;
    if (zoh_step(step->stacked, (long)step->samples, n, m, r->x, r->u, mode->table,
                 (long)mode->table_len, x_end, mode->cd, p, y) != 0)
        return 1;
    memcpy(r->x, x_end, (size_t)n * sizeof(double));
    memcpy(r->y, y, (size_t)p * sizeof(double));
    r->y_valid = 1;
    r->time_s = target_s;
    r->cycles = cycles;
    r->syncs++;
    r->native_syncs++;
    if (r->log_on) {
        r->log_cycles[r->log_len] = cycles;
        memcpy(r->log_values + r->log_len * (uint64_t)p, y, (size_t)p * sizeof(double));
        r->log_len++;
    }
    return 0;
}

/* PlantRunner.set_input: 0 done, 1 for Python to do all of it (nothing touched). Not
   while C may not commit (ok 0): once Python holds the plant, this record is stale, and
   a store at its last committed cycle would otherwise land here, not in the plant. */
int zt_set_input(zt_plant *r, uint32_t index, double value, uint64_t cycles)
{
    if (!r->ok || index >= r->m || zt_advance(r, cycles) != 0)
        return 1;
    if (r->u[index] == value)
        return 0;
    r->u[index] = value;
    r->y_valid = 0;
    return 0;
}

/* A word store to the DAC's DR at `cycle` (the C-timed write's native apply): 0 applied,
   1 for Python to apply it (nothing touched). */
int zt_dac_store(void *state, uint64_t offset, uint64_t value, uint64_t cycle)
{
    zt_dac *d = state;
    (void)offset;
    if (!d->ok || !d->enabled || d->log_len >= d->log_cap)
        return 1;
    uint32_t stored = (uint32_t)value & DAC_FULL_SCALE;
    double volts = (double)stored / (double)DAC_FULL_SCALE * d->reference_V;
    if (zt_set_input(d->plant, d->input, volts, cycle) != 0)
        return 1;
    d->code = stored;
    d->accepted++;
    d->log_cycles[d->log_len] = cycle;
    d->log_volts[d->log_len] = volts;
    d->log_len++;
    d->native_writes++;
    return 0;
}

/* ServoDemodulator._on_mark at `cycle`, as a source of the native wake (_wake.c's
   source_fire_fn): the exception it pends, -1 none, or SOURCE_NOT_FIRED for Python to fire
   it (nothing touched: a plant crossing on the way, a full log, a position Python
   reports). The next mark's cycle and sequence are left where the wake reads them. */
int32_t zt_fire_mark(void *state, uint64_t cycle, uint64_t *sequence_counter,
                     uint64_t horizon)
{
    zt_servo *s = state;
    uint32_t *words = s->words;
    uint32_t cr = words[0];
    int32_t pend = -1;
    (void)horizon;
    if (cr & CR_EN) {
        zt_plant *r = s->plant;
        if (s->record && s->log_len >= s->log_cap)
            return SOURCE_NOT_FIRED;
        if (zt_advance(r, cycle) != 0 || !r->y_valid || r->cycles != cycle)
            return SOURCE_NOT_FIRED;
        double position = r->y[s->position_output];
        if (!isfinite(position))
            return SOURCE_NOT_FIRED;  /* Python raises it */
        int64_t track = (int64_t)floor(position + 0.5);
        /* round() to the nearest, ties to even: the default rounding mode */
        int64_t pes = (int64_t)nearbyint((position - (double)track) * PES_ONE_TRACK);
        s->track = track;
        s->pes = pes;
        words[2] = (uint32_t)track;
        words[3] = (uint32_t)pes;
        words[7] = (uint32_t)cycle;
        if (s->record) {
            s->log_cycles[s->log_len] = cycle;
            s->log_positions[s->log_len] = position;
            s->log_tracks[s->log_len] = track;
            s->log_pes[s->log_len] = pes;
            s->log_len++;
        }
        uint32_t sr = words[1];
        words[1] = sr | ((sr & SR_MARK) ? (SR_MARK | SR_OVR) : SR_MARK);
        if ((cr & CR_IE) && s->irq >= 0)
            pend = s->irq;
    }
    s->count++;
    words[4] = (uint32_t)s->count;
    s->wake_cycle = (s->count + 1) * s->period_numerator / s->period_denominator;
    s->wake_sequence = (*sequence_counter)++;  /* the reschedule's, as in Python */
    s->native_marks++;
    return pend;
}
