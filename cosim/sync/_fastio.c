/*
 * The native fast path of the co-simulation's hot peripheral accesses (cosim/sync/fastio.py).
 *
 * Unicorn calls fio_mmio_read / fio_mmio_write directly for the pages of the devices
 * this module serves. A DAC data write and an ADC conversion start (single mode) are
 * timed to the exact cycle of the accessing instruction from the registers, as
 * cosim/iss/access_locator.py does, and advance a linear plant held here: x, u and
 * M(h) = [Phi(h) - I, Gamma(h)] per interval of h cycles, filled by Python on a miss.
 * Everything else (other registers, a replay, an access the registers cannot time, a
 * plant with trace listeners) goes to the Python callbacks as before.
 *
 * The plant's arithmetic is defined here and used for every advance of a native plant,
 * from C and from Python (fio_plant_advance), so both paths give the same bits: each
 * sum runs left to right, with no fused multiply-add (built with -ffp-contract=off).
 * Times are integer CPU cycles; no wall clock is read.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "_access_plan.h"

#define FIO_MAX_STATES 16
#define FIO_MAX_INPUTS 8
#define FIO_MAX_OUTPUTS 16
#define FIO_M_SLOTS 256           /* power of two */
#define FIO_WORDS_PER_PAGE 1024
#define FIO_MAX_DEVICES 8

#define KIND_PYTHON 0
#define KIND_DAC_DR 1               /* writes */
#define KIND_ADC_CR 2
#define KIND_W1C 3
#define KIND_ADC_DR 1               /* reads */
#define KIND_ADC_SR 2

#define ADC_CR_EN 0x1u
#define ADC_CR_START 0x2u
#define ADC_CR_CONT 0x4u
#define ADC_CR_SCAN 0x8u
#define ADC_CR_EOCIE 0x10u
#define ADC_CR_EOSIE 0x20u
#define ADC_SR_EOC 0x1u
#define ADC_SR_BUSY 0x2u
#define ADC_SR_OVR 0x4u
#define ADC_SR_EOS 0x8u
#define ADC_FULL_SCALE 4095.0
#define NO_DUE UINT64_MAX

typedef int (*reg_read_fn)(void *uc, int regid, void *value);
typedef uint64_t (*py_read_fn)(void *uc, uint64_t offset, unsigned size, void *user);
typedef void (*py_write_fn)(void *uc, uint64_t offset, unsigned size, uint64_t value,
                            void *user);
/* Fills M for an interval of delta cycles into out (n rows of n + m); 0 on success. */
typedef int (*fill_fn)(uint64_t delta_cycles, double *out);

typedef struct {
    uint64_t delta;                     /* 0: slot empty */
    double *matrix;                     /* n rows of n + m */
} fio_m_slot;

/* Mirrored field for field by FastIoState in fastio.py. */
typedef struct {
    /* the plant */
    uint32_t n, m, p, plant_ok;         /* plant_ok 0: nobody may advance it from C */
    uint64_t cycles, syncs;
    double x[FIO_MAX_STATES], u[FIO_MAX_INPUTS];
    double c[FIO_MAX_OUTPUTS * FIO_MAX_STATES], d[FIO_MAX_OUTPUTS * FIO_MAX_INPUTS];
    fill_fn fill;
    /* the CPU */
    void *uc;
    reg_read_fn reg_read;
    uint64_t *clock_cycles, *deadline_cycles;
    uint32_t *block_address, *block_size;
    access_plan_fn plan;  /* fio_set_plan stores Python's answer */
    uint32_t replay_pending, pending;   /* pending: a start for Python to schedule */
    uint64_t native_accesses, python_accesses;
    /* A conversion that ends here, in C, with no interrupt: the scheduler's event order
     * (cycle, priority 0, sequence drawn from its own counter) decides when. */
    uint64_t *sequence_counter;
    uint64_t due_cycle, due_sequence;   /* NO_DUE: none */
    void *due_adc;
    /* owned by C */
    fio_m_slot *m_slots;
    double *m_storage;
    access_plan *plans;
} fio_state;

typedef struct {
    uint32_t enabled, code, native_ok;
    int32_t input;                      /* plant input index, -1: not the native plant */
    double reference_V;
    uint64_t accepted;                  /* writes taken natively since the last flush */
    uint64_t *log_cycles;               /* (cycle, volts) of each change of output */
    double *log_volts;
    uint64_t log_len, log_cap;
} fio_dac;

typedef struct {
    uint32_t cr, cr_dirty, sr, chsel, channels, native_ok, start_pending, start_channel;
    uint64_t conversion_cycles, start_cycle;
    double start_volts;
    int32_t sources[8];                 /* plant output per channel, -1: not native */
    uint32_t dr, quiet_ok;              /* DR's value; quiet_ok: no noise, may end in C */
    double reference_V, offset_V;
    uint32_t results[8];                /* DATAn */
    /* (cycle sampled, channel, volts, code) of each conversion ended in C */
    uint64_t *log_cycles;
    uint32_t *log_channels, *log_codes;
    double *log_volts;
    uint64_t log_len, log_cap;
} fio_adc;

/* A write-one-to-clear status register whose clears wait here until Python looks. */
typedef struct {
    uint32_t pending_clear, reserved;
} fio_w1c;

typedef struct {
    fio_state *state;
    uint64_t page;                      /* the page's address */
    py_read_fn py_read;
    py_write_fn py_write;
    uint8_t kind[FIO_WORDS_PER_PAGE];   /* what serves a write of each word */
    uint8_t read_kind[FIO_WORDS_PER_PAGE];
    uint8_t slot[FIO_WORDS_PER_PAGE];
    void *devices[FIO_MAX_DEVICES];
} fio_region;

uint64_t fio_sizeof_state(void) { return sizeof(fio_state); }
uint64_t fio_sizeof_dac(void) { return sizeof(fio_dac); }
uint64_t fio_sizeof_adc(void) { return sizeof(fio_adc); }
uint64_t fio_sizeof_region(void) { return sizeof(fio_region); }
uint64_t fio_sizeof_w1c(void) { return sizeof(fio_w1c); }

int fio_init(fio_state *s)
{
    uint64_t width = (uint64_t)s->n * (s->n + s->m);
    s->m_slots = calloc(FIO_M_SLOTS, sizeof(fio_m_slot));
    s->m_storage = calloc(FIO_M_SLOTS * (width ? width : 1), sizeof(double));
    s->plans = calloc(ACCESS_PLAN_SLOTS, sizeof(access_plan));
    if (!s->m_slots || !s->m_storage || !s->plans)
        return -1;
    for (uint64_t i = 0; i < FIO_M_SLOTS; i++)
        s->m_slots[i].matrix = s->m_storage + i * width;
    return 0;
}

void fio_free(fio_state *s)
{
    free(s->m_slots);
    free(s->m_storage);
    free(s->plans);
    s->m_slots = NULL;
    s->m_storage = NULL;
    s->plans = NULL;
}

void fio_adc_free(fio_adc *adc)
{
    free(adc->log_cycles);
    free(adc->log_channels);
    free(adc->log_codes);
    free(adc->log_volts);
    adc->log_cycles = NULL;
    adc->log_channels = adc->log_codes = NULL;
    adc->log_volts = NULL;
    adc->log_len = adc->log_cap = 0;
}

void fio_dac_free(fio_dac *dac)
{
    free(dac->log_cycles);
    free(dac->log_volts);
    dac->log_cycles = NULL;
    dac->log_volts = NULL;
    dac->log_len = dac->log_cap = 0;
}

/* Forget every cached plan (the code changed). */
void fio_forget_plans(fio_state *s)
{
    access_forget_plans(s->plans);
}

/* How many blocks have a plan (tests). */
uint32_t fio_plan_count(const fio_state *s)
{
    uint32_t count = 0;
    for (uint32_t k = 0; k < ACCESS_PLAN_SLOTS; k++)
        count += s->plans[k].count != 0;
    return count;
}

/* --- the plant ------------------------------------------------------------------- */

static const double *m_for(fio_state *s, uint64_t delta)
{
    uint64_t hash = (delta * 0x9E3779B97F4A7C15ull) >> 32;
    for (uint64_t probe = 0; probe < FIO_M_SLOTS; probe++) {
        fio_m_slot *slot = &s->m_slots[(hash + probe) & (FIO_M_SLOTS - 1)];
        if (slot->delta == delta)
            return slot->matrix;
        if (slot->delta == 0) {
            if (s->fill(delta, slot->matrix) != 0)
                return NULL;
            slot->delta = delta;
            return slot->matrix;
        }
    }
    /* Full: start again (M is a function of delta alone, so results do not change). */
    for (uint64_t i = 0; i < FIO_M_SLOTS; i++)
        s->m_slots[i].delta = 0;
    return m_for(s, delta);
}

/* Advance the plant to ``cycles`` with u held: x += M(h) [x; u]. 0, or -1 when the
 * matrices could not be had (Python raised; the state is unchanged). */
int fio_plant_advance(fio_state *s, uint64_t cycles)
{
    if (cycles <= s->cycles)
        return 0;
    const double *mat = m_for(s, cycles - s->cycles);
    if (mat == NULL)
        return -1;
    uint32_t n = s->n, m = s->m, width = n + m;
    double z[FIO_MAX_STATES + FIO_MAX_INPUTS];
    memcpy(z, s->x, n * sizeof(double));
    memcpy(z + n, s->u, m * sizeof(double));
    for (uint32_t i = 0; i < n; i++) {
        const double *row = mat + (uint64_t)i * width;
        double sum = 0.0;
        for (uint32_t j = 0; j < width; j++)
            sum += row[j] * z[j];
        s->x[i] = z[i] + sum;
    }
    s->cycles = cycles;
    s->syncs += 1;
    return 0;
}

/* Output ``k`` at the committed instant: C x + D u, summed left to right. */
double fio_plant_output(const fio_state *s, uint32_t k)
{
    double sum = 0.0;
    for (uint32_t j = 0; j < s->n; j++)
        sum += s->c[k * s->n + j] * s->x[j];
    for (uint32_t j = 0; j < s->m; j++)
        sum += s->d[k * s->m + j] * s->u[j];
    return sum;
}

/* --- where an access came from ---------------------------------------------------- */

/* Store a block's plan (access_set_plan). */
int fio_set_plan(fio_state *s, uint32_t block_address, uint32_t block_size, uint32_t is_write,
                 uint32_t block_cycles, uint32_t it_block, uint32_t usable, uint32_t count,
                 const access_candidate *candidates)
{
    access_set_plan(s->plans, block_address, block_size, is_write, block_cycles, it_block,
                    usable, count, candidates);
    return 0;
}

/* The exact cycle of the access, or -1 when only Python (stop-and-replay) can time it. */
static int64_t cycle_of_access(fio_state *s, uint32_t address, uint32_t is_write,
                               uint32_t value)
{
    return access_cycle_in_block(s->plans, s->plan, *s->block_address, *s->block_size,
                                 *s->clock_cycles, address, is_write, value, s->reg_read,
                                 s->uc);
}

/* --- the devices ------------------------------------------------------------------- */

static int dac_log_room(fio_dac *dac)
{
    if (dac->log_len == dac->log_cap) {
        uint64_t cap = dac->log_cap ? 2 * dac->log_cap : 256;
        uint64_t *cycles = realloc(dac->log_cycles, cap * sizeof(uint64_t));
        if (cycles == NULL)
            return -1;
        dac->log_cycles = cycles;
        double *volts_log = realloc(dac->log_volts, cap * sizeof(double));
        if (volts_log == NULL)
            return -1;
        dac->log_volts = volts_log;
        dac->log_cap = cap;
    }
    return 0;
}

/* DAC DR: the output changes at the exact cycle of the store. 1 when served. */
static int dac_write_dr(fio_state *s, fio_dac *dac, uint32_t address, uint32_t value)
{
    if (!dac->native_ok || !dac->enabled || dac->input < 0 || dac_log_room(dac) != 0)
        return 0;
    int64_t cycle = cycle_of_access(s, address, 1, value);
    if (cycle < 0)
        return 0;
    uint32_t code = value & 0xFFFu;
    double volts = (double)code / 4095.0 * dac->reference_V;
    if (fio_plant_advance(s, (uint64_t)cycle) != 0)
        return 0;
    dac->code = code;
    dac->accepted++;
    dac->log_cycles[dac->log_len] = (uint64_t)cycle;
    dac->log_volts[dac->log_len] = volts;
    dac->log_len++;
    s->u[dac->input] = volts;
    return 1;
}

static int adc_log_room(fio_adc *adc)
{
    if (adc->log_len < adc->log_cap)
        return 0;
    uint64_t cap = adc->log_cap ? 2 * adc->log_cap : 256;
    uint64_t *cycles = realloc(adc->log_cycles, cap * sizeof(uint64_t));
    if (cycles == NULL)
        return -1;
    adc->log_cycles = cycles;
    uint32_t *channels = realloc(adc->log_channels, cap * sizeof(uint32_t));
    if (channels == NULL)
        return -1;
    adc->log_channels = channels;
    uint32_t *codes = realloc(adc->log_codes, cap * sizeof(uint32_t));
    if (codes == NULL)
        return -1;
    adc->log_codes = codes;
    double *volts = realloc(adc->log_volts, cap * sizeof(double));
    if (volts == NULL)
        return -1;
    adc->log_volts = volts;
    adc->log_cap = cap;
    return 0;
}

/* ADC CR: a conversion start samples its channel at the exact cycle of the store. */
static int adc_write_cr(fio_state *s, fio_adc *adc, uint32_t address, uint32_t value)
{
    uint32_t stored = value & 0x3Fu;
    if (!adc->native_ok || stored & ADC_CR_SCAN || adc->channels == 0 || adc->start_pending ||
        s->due_adc == adc)
        return 0;  /* (a conversion ending in C: Python hands it to the scheduler first) */
    int starts = (stored & ADC_CR_START) && (stored & ADC_CR_EN) && !(adc->sr & ADC_SR_BUSY);
    uint32_t channel = adc->chsel % adc->channels;
    if (starts && adc->sources[channel] < 0)
        return 0;
    /* It ends in C when nothing at its end needs Python: no interrupt, no next start. */
    int quiet = starts && adc->quiet_ok && s->due_cycle == NO_DUE &&
                !(stored & (ADC_CR_CONT | ADC_CR_EOCIE | ADC_CR_EOSIE));
    if (quiet && adc_log_room(adc) != 0)
        return 0;
    int64_t cycle = cycle_of_access(s, address, 1, value);
    if (cycle < 0)
        return 0;
    if (starts && fio_plant_advance(s, (uint64_t)cycle) != 0)
        return 0;
    adc->cr = stored & ~ADC_CR_START;  /* START is a trigger and reads 0 */
    adc->cr_dirty = 1;
    if (!starts)
        return 1;
    adc->sr |= ADC_SR_BUSY;
    adc->start_cycle = (uint64_t)cycle;
    adc->start_channel = channel;
    adc->start_volts = fio_plant_output(s, (uint32_t)adc->sources[channel]);
    uint64_t done = (uint64_t)cycle + adc->conversion_cycles;
    if (quiet) {
        s->due_cycle = done;
        s->due_sequence = (*s->sequence_counter)++;
        s->due_adc = adc;
    } else {
        adc->start_pending = 1;
        s->pending = 1;
    }
    /* The end of conversion is an event: stop the CPU there at the latest. */
    if (done < *s->deadline_cycles)
        *s->deadline_cycles = done;
    return 1;
}

/* End the conversion due in C, as Adc._complete does for a single conversion whose CR
 * asks for no interrupt and no continuation. */
void fio_complete_due(fio_state *s)
{
    fio_adc *adc = s->due_adc;
    if (adc == NULL || s->due_cycle == NO_DUE)
        return;
    double scaled = (adc->start_volts + adc->offset_V) / adc->reference_V * ADC_FULL_SCALE;
    double rounded = nearbyint(scaled);  /* ties to even, as Python's round */
    uint32_t code = rounded <= 0.0 ? 0u : rounded >= ADC_FULL_SCALE ? 4095u : (uint32_t)rounded;
    uint64_t k = adc->log_len++;  /* room was made at the start */
    adc->log_cycles[k] = adc->start_cycle;
    adc->log_channels[k] = adc->start_channel;
    adc->log_volts[k] = adc->start_volts;
    adc->log_codes[k] = code;
    if (adc->sr & ADC_SR_EOC)
        adc->sr |= ADC_SR_OVR;
    adc->results[adc->start_channel] = code;
    adc->dr = code;
    adc->sr |= ADC_SR_EOC | ADC_SR_EOS;
    adc->sr &= ~ADC_SR_BUSY;
    s->due_cycle = NO_DUE;
    s->due_adc = NULL;
}

/* --- Unicorn's callbacks ---------------------------------------------------------- */

/* Reads have no side effect on the plant and need no exact instant: DR (which clears
 * EOC) and SR of an ADC. */
uint64_t fio_mmio_read(void *uc, uint64_t offset, unsigned size, void *user)
{
    fio_region *region = user;
    uint32_t word = (uint32_t)(offset >> 2) & (FIO_WORDS_PER_PAGE - 1);
    uint8_t kind = region->read_kind[word];
    if (kind != KIND_PYTHON && size == 4 && !(offset & 3)) {
        fio_adc *adc = region->devices[region->slot[word]];
        region->state->native_accesses++;
        if (kind == KIND_ADC_DR) {
            adc->sr &= ~ADC_SR_EOC;
            return adc->dr;
        }
        return adc->sr;
    }
    region->state->python_accesses++;
    return region->py_read(uc, offset, size, NULL);
}

void fio_mmio_write(void *uc, uint64_t offset, unsigned size, uint64_t value, void *user)
{
    fio_region *region = user;
    fio_state *s = region->state;
    uint32_t word = (uint32_t)(offset >> 2) & (FIO_WORDS_PER_PAGE - 1);
    uint8_t kind = region->kind[word];
    if (kind != KIND_PYTHON && size == 4 && !(offset & 3)) {
        void *device = region->devices[region->slot[word]];
        int served = 0;
        if (kind == KIND_W1C) {
            /* Untimed, and no replay is ever of it: the clear waits for Python. */
            ((fio_w1c *)device)->pending_clear |= (uint32_t)value;
            served = 1;
        } else if (s->plant_ok && !s->replay_pending) {
            uint32_t address = (uint32_t)(region->page + offset);
            if (kind == KIND_DAC_DR)
                served = dac_write_dr(s, device, address, (uint32_t)value);
            else if (kind == KIND_ADC_CR)
                served = adc_write_cr(s, device, address, (uint32_t)value);
        }
        if (served) {
            s->native_accesses++;
            return;
        }
    }
    s->python_accesses++;
    region->py_write(uc, offset, size, value, NULL);
}
