/*
 * The native path of GPIO output writes against the hybrid stepper (cosim/sync/fastgpio.py,
 * cosim/sync/native_stepper.py).
 *
 * The plant half is PlantRunner.advance_to and set_input for the stepper on its DOPRI5:
 * integrate to the instant with the inputs held, locate each halt or release event, apply
 * the plant's on_event, go on to the instant, commit; then change an input and apply
 * on_inputs. It is the Python sequence step for step (AdaptiveSolver._segment,
 * advance_with_events, StepperMotor.on_event and direction_for, BridgeChannel.driven_V),
 * on the very DOPRI5 code the adaptive solver's native kernel runs (_dopri.c, included),
 * so every state, event and output has the bits of the Python runner with the native
 * DOPRI5. A new integration starts at the step size the last one reached (the adaptive
 * solver's step hint); continuing an integration recomputes nothing that differs from a
 * restart at that step size, so one rule serves both.
 *
 * The GPIO half is Unicorn's write callback for the GPIO page: a BSRR or ODR store is
 * timed from the registers (the plan of cosim/iss/access_locator.py, as _fastio.c does),
 * the changed output pins are applied to the plant through their ports at that cycle, and
 * the pin changes and the plant's commits are logged for Python to fold in (trace
 * observers, trace samples). Whatever it cannot do (no plan, a pin whose sink is Python's,
 * a replay, Python asked for it) goes to the Python callback as before. Integer cycles
 * throughout; no wall clock.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "_access_plan.h"

#include "../analog/native/_dopri.c"

#define FG_PINS 16
#define FG_STATES 4
#define FG_OUTPUTS 6
#define FG_PORTS_PER_PAGE 4        /* 0x400-byte ports on a 4 KiB page */
#define FG_NEGLIGIBLE_ULPS 8.0
#define FG_MAX_EVENTS_PER_SYNC 1000000

#define GPIO_ODR 0x08u
#define GPIO_BSRR 0x0Cu
#define MODE_OUTPUT 1u
#define SINK_NONE (-2)              /* an unconnected pin: a change goes nowhere */
#define SINK_PYTHON (-1)            /* a sink only Python can drive */

#define HALT 0
#define RELEASE 1

enum { FG_OK = 0, FG_NEED_HINT = 1, FG_FAILED = -1, FG_NO_MEMORY = -2, FG_CHATTER = -3 };

static const double PI = 3.141592653589793;

typedef int (*fg_reg_read_fn)(void *uc, int regid, void *value);
typedef void (*fg_py_write_fn)(void *uc, uint64_t offset, unsigned size, uint64_t value,
                               void *user);
typedef uint64_t (*fg_py_read_fn)(void *uc, uint64_t offset, unsigned size, void *user);

/* Mirrored by StepperState in native_stepper.py. */
typedef struct {
    uint64_t cycles, syncs;
    double clock_hz, time_s;
    double x[FG_STATES], u[FG_STATES];
    int32_t direction, hint_valid;
    double hint_h, hint_t;             /* the next integration's first step and from when */
    /* the plant's parameters, as StepperMotor binds them */
    double n, k, r, inv_l, detent, inv_j, viscous, friction, drive_V;
    int32_t n_events, log_samples;     /* log_samples: someone listens to every commit */
    double rtol, max_step, event_tolerance_s;
    double atol[FG_STATES];
    const tableau_t *tableau;
    /* events located (cycle the CPU saw, exact time, index), commits (cycle, outputs) */
    uint64_t *event_cycles;
    double *event_times;
    int32_t *event_index;
    uint64_t event_len, event_cap;
    uint64_t *sample_cycles;
    double *sample_values;             /* FG_OUTPUTS per commit */
    uint64_t sample_len, sample_cap;
    double failed_t;                   /* where the integration failed (FG_FAILED) */
} fg_plant;

/* The CPU side, for timing a store; mirrored by GpioCpu in fastgpio.py. */
typedef struct {
    void *uc;
    fg_reg_read_fn reg_read;
    uint64_t *clock_cycles;
    uint32_t *block_address, *block_size;
    access_plan_fn plan;
    uint32_t replay_pending, reserved;
    /* The flag MmioAccesses sets while a stopped access waits to be replayed: this
       record's replay_pending, or that of another native path sharing the CPU. */
    uint32_t *replay_flag;
    uint64_t native_accesses, python_accesses;
    access_plan *plans;                /* owned by C */
} fg_cpu;

/* One port; mirrored by GpioNative in fastgpio.py. */
typedef struct {
    fg_plant *plant;
    uint32_t moder, odr, driven_odr, ok;   /* ok: Python lets C serve its output writes */
    uint32_t observed, dirty;              /* observed: pins whose changes are logged */
    uint32_t bsrr, bsrr_written;           /* the last BSRR store, kept as the bank does */
    int32_t sink[FG_PINS];                 /* plant input, SINK_NONE or SINK_PYTHON */
    double high[FG_PINS], low[FG_PINS];
    uint64_t *log_cycles;
    uint32_t *log_changes;                 /* pin | level << 8 */
    uint64_t log_len, log_cap;
} fg_port;

typedef struct {
    fg_cpu *cpu;
    uint64_t page;
    fg_py_read_fn py_read;
    fg_py_write_fn py_write;
    fg_port *ports[FG_PORTS_PER_PAGE];
} fg_region;


uint64_t fg_sizeof_plant(void) { return sizeof(fg_plant); }
uint64_t fg_sizeof_cpu(void) { return sizeof(fg_cpu); }
uint64_t fg_sizeof_port(void) { return sizeof(fg_port); }
uint64_t fg_sizeof_region(void) { return sizeof(fg_region); }

/* ---- growing logs ------------------------------------------------------------------ */

static int grow(void **pointer, uint64_t cap, size_t item)
{
    void *grown = realloc(*pointer, cap * item);
    if (grown == NULL)
        return -1;
    *pointer = grown;
    return 0;
}

static int event_room(fg_plant *p)
{
    if (p->event_len < p->event_cap)
        return 0;
    uint64_t cap = p->event_cap ? 2 * p->event_cap : 256;
    if (grow((void **)&p->event_cycles, cap, sizeof(uint64_t)) ||
        grow((void **)&p->event_times, cap, sizeof(double)) ||
        grow((void **)&p->event_index, cap, sizeof(int32_t)))
        return -1;
    p->event_cap = cap;
    return 0;
}

static int sample_room(fg_plant *p)
{
    if (p->sample_len < p->sample_cap)
        return 0;
    uint64_t cap = p->sample_cap ? 2 * p->sample_cap : 256;
    if (grow((void **)&p->sample_cycles, cap, sizeof(uint64_t)) ||
        grow((void **)&p->sample_values, cap * FG_OUTPUTS, sizeof(double)))
        return -1;
    p->sample_cap = cap;
    return 0;
}

static int pin_room(fg_port *port)
{
    if (port->log_len < port->log_cap)
        return 0;
    uint64_t cap = port->log_cap ? 2 * port->log_cap : 256;
    if (grow((void **)&port->log_cycles, cap, sizeof(uint64_t)) ||
        grow((void **)&port->log_changes, cap, sizeof(uint32_t)))
        return -1;
    port->log_cap = cap;
    return 0;
}

void fg_plant_free(fg_plant *p)
{
    free(p->event_cycles);
    free(p->event_times);
    free(p->event_index);
    free(p->sample_cycles);
    free(p->sample_values);
    p->event_cycles = p->sample_cycles = NULL;
    p->event_times = p->sample_values = NULL;
    p->event_index = NULL;
    p->event_len = p->event_cap = p->sample_len = p->sample_cap = 0;
}

void fg_port_free(fg_port *port)
{
    free(port->log_cycles);
    free(port->log_changes);
    port->log_cycles = NULL;
    port->log_changes = NULL;
    port->log_len = port->log_cap = 0;
}

/* ---- the stepper (StepperMotor) ------------------------------------------------------ */

static double torque(const fg_plant *p, double angle, double i_a, double i_b)
{
    double electrical = p->n * angle;
    return p->k * (i_b * cos(electrical) - i_a * sin(electrical))
           - p->detent * sin(4.0 * electrical);
}

static int32_t direction_at_rest(const fg_plant *p, double torque_N_m)
{
    if (p->friction <= 0.0)
        return torque_N_m >= 0.0 ? 1 : -1;
    if (fabs(torque_N_m) < p->friction)
        return 0;
    return torque_N_m > 0.0 ? 1 : -1;
}

static int32_t direction_for(const fg_plant *p, const double *x)
{
    double speed = x[1];
    if (speed != 0.0)
        return speed > 0.0 ? 1 : -1;
    return direction_at_rest(p, torque(p, x[0], x[2], x[3]));
}

static void on_event(fg_plant *p, int index, double *x)
{
    if (index == HALT)
        x[1] = 0.0;
    p->direction = direction_for(p, x);
    if (index == RELEASE && p->direction == 0) {
        double t = torque(p, x[0], x[2], x[3]);
        p->direction = t >= 0.0 ? 1 : -1;
    }
}

/* BridgeChannel.driven_V: forward, reverse or brake, the enable jumpered high. */
static double driven_V(const fg_plant *p, double in_a, double in_b)
{
    int high_a = in_a >= 0.5, high_b = in_b >= 0.5;
    if (high_a == high_b)
        return 0.0;
    return high_a ? p->drive_V : -p->drive_V;
}

/* StepperMotor._native_kernel for the present inputs and mode. */
static void kernel_for(const fg_plant *p, model_t *m)
{
    double *q = m->params;
    m->kernel = KERNEL_STEPPER;
    m->n_states = FG_STATES;
    m->n_events = p->n_events;
    m->directions[0] = -1;
    m->directions[1] = 1;
    q[S_N] = p->n;
    q[S_K] = p->k;
    q[S_R] = p->r;
    q[S_INV_L] = p->inv_l;
    q[S_DETENT] = p->detent;
    q[S_INV_J] = p->inv_j;
    q[S_VISCOUS] = p->viscous;
    q[S_FRICTION_SIGNED] = (double)p->direction * p->friction;
    q[S_V_A] = driven_V(p, p->u[0], p->u[1]);
    q[S_V_B] = driven_V(p, p->u[2], p->u[3]);
    q[S_STUCK] = p->direction == 0 ? 1.0 : 0.0;
    q[S_DIRECTION] = (double)p->direction;
    q[S_FRICTION] = p->friction;
}

/* StepperMotor.output: the states, rotor_steps and the torque. */
void fg_outputs(const fg_plant *p, double *out)
{
    double angle = p->x[0], speed = p->x[1], i_a = p->x[2], i_b = p->x[3];
    out[0] = angle;
    out[1] = speed;
    out[2] = i_a;
    out[3] = i_b;
    out[4] = (p->n * angle - PI / 4.0) / (PI / 2.0);
    out[5] = torque(p, angle, i_a, i_b);
}

static double ulp_of(double x) { return nextafter(x, INFINITY) - x; }

/* PlantRunner.advance_to: to the instant of ``cycles``, inputs held. On any failure
 * nothing changes (the logs are cut back), so Python can repeat the call to raise. */
int fg_advance(fg_plant *p, uint64_t cycles)
{
    if (cycles <= p->cycles)
        return FG_OK;
    double target = (double)cycles / p->clock_hz;
    if (p->log_samples && sample_room(p) != 0)
        return FG_NO_MEMORY;
    double t = p->time_s, x[FG_STATES];
    memcpy(x, p->x, sizeof x);
    int32_t direction = p->direction;
    double hint_h = p->hint_h, hint_t = p->hint_t;
    uint64_t events_before = p->event_len;
    int status = FG_OK;
    model_t model;
    dopri_state_t st;
    memset(&st, 0, sizeof st);
    st.max_step = p->max_step;
    st.rtol = p->rtol;
    st.event_tolerance_s = p->event_tolerance_s;
    for (int i = 0; i < FG_STATES; i++)
        st.atol[i] = p->atol[i];
    for (long guard = 0; t < target; guard++) {
        if (guard >= FG_MAX_EVENTS_PER_SYNC) {
            status = FG_CHATTER;
            break;
        }
        if (target - t <= FG_NEGLIGIBLE_ULPS * ulp_of(target))
            break;   /* (AdaptiveSolver._segment: no time at all) */
        if (!p->hint_valid || t < p->hint_t) {
            status = FG_NEED_HINT;   /* a fresh start's first step: Python's estimate */
            break;
        }
        kernel_for(p, &model);
        st.t = t;
        st.t_bound = target;
        st.h_abs = py_min(p->hint_h, st.max_step);
        for (int i = 0; i < FG_STATES; i++)
            st.y[i] = x[i];
        st.fresh = 1;
        int outcome = cosim_dopri_run(p->tableau, &model, &st);
        if (outcome == RUN_EVENT) {
            p->hint_h = st.h_abs;
            p->hint_t = st.step_start_t;
            double event_t = st.event_t;
            for (int i = 0; i < FG_STATES; i++)
                x[i] = st.event_y[i];
            on_event(p, st.event_index, x);
            if (event_room(p) != 0) {
                status = FG_NO_MEMORY;
                break;
            }
            double seen = ceil(event_t * p->clock_hz);
            double floor_cycles = (double)p->cycles;
            uint64_t cycle = seen <= floor_cycles ? p->cycles : (uint64_t)seen;
            if (cycle > cycles)
                cycle = cycles;
            p->event_cycles[p->event_len] = cycle;
            p->event_times[p->event_len] = event_t;
            p->event_index[p->event_len] = st.event_index;
            p->event_len++;
            t = event_t;
            continue;
        }
        if (outcome != RUN_REACHED) {
            status = FG_FAILED;
            p->failed_t = st.t;
            break;
        }
        p->hint_h = st.h_abs;
        p->hint_t = target;
        for (int i = 0; i < FG_STATES; i++)
            x[i] = st.y[i];
        break;
    }
    if (status != FG_OK) {
        p->direction = direction;
        p->hint_h = hint_h;
        p->hint_t = hint_t;
        p->event_len = events_before;
        return status;
    }
    memcpy(p->x, x, sizeof x);
    p->time_s = target;
    p->cycles = cycles;
    p->syncs++;
    if (p->log_samples) {
        uint64_t k = p->sample_len++;
        p->sample_cycles[k] = cycles;
        fg_outputs(p, p->sample_values + k * FG_OUTPUTS);
    }
    return FG_OK;
}

/* PlantRunner.set_input: advance to ``cycles``, then change input ``index``. */
int fg_set_input(fg_plant *p, uint32_t index, double value, uint64_t cycles)
{
    int status = fg_advance(p, cycles);
    if (status != FG_OK)
        return status;
    if (p->u[index] == value)
        return FG_OK;
    p->u[index] = value;
    p->direction = direction_for(p, p->x);   /* StepperMotor.on_inputs */
    return FG_OK;
}

/* ---- timing a store (as cosim/iss/access_locator.py; the same plans as _fastio.c) ---- */

int fg_cpu_init(fg_cpu *c)
{
    c->plans = calloc(ACCESS_PLAN_SLOTS, sizeof(access_plan));
    return c->plans ? 0 : -1;
}

void fg_cpu_free(fg_cpu *c)
{
    free(c->plans);
    c->plans = NULL;
}

void fg_forget_plans(fg_cpu *c)
{
    if (c->plans)
        access_forget_plans(c->plans);
}

int fg_set_plan(fg_cpu *c, uint32_t block_address, uint32_t block_size, uint32_t is_write,
                uint32_t block_cycles, uint32_t it_block, uint32_t usable, uint32_t count,
                const access_candidate *candidates)
{
    access_set_plan(c->plans, block_address, block_size, is_write, block_cycles, it_block,
                    usable, count, candidates);
    return 0;
}

/* The exact cycle of the access being served, or -1 when only stop-and-replay can time
 * it: MmioAccesses._cycle_of_access for an access that need not stop right after. */
int64_t fg_cycle_of_access(fg_cpu *c, uint32_t address, uint32_t is_write, uint32_t value)
{
    return access_cycle_in_block(c->plans, c->plan, *c->block_address, *c->block_size,
                                 *c->clock_cycles, address, is_write, value, c->reg_read,
                                 c->uc);
}

/* ---- the port ----------------------------------------------------------------------- */

/* GpioPort._drive for a new ODR at ``cycle``: 1 when served, 0 for Python (nothing
 * applied then). Every changed output pin must be one C can drive. */
static int drive(fg_port *port, uint32_t new_odr, uint64_t cycle)
{
    uint32_t changed = (port->driven_odr ^ new_odr) & 0xFFFFu;
    uint32_t outputs = 0, logged = 0, to_plant = 0;
    for (int pin = 0; pin < FG_PINS; pin++) {
        uint32_t bit = 1u << pin;
        if (!(changed & bit) || ((port->moder >> (2 * pin)) & 3u) != MODE_OUTPUT)
            continue;
        if (port->sink[pin] == SINK_PYTHON)
            return 0;
        outputs |= bit;
        if (port->sink[pin] >= 0)
            to_plant = 1;
        if (port->observed & bit)
            logged++;
    }
    fg_plant *p = port->plant;
    if (to_plant && p == NULL)
        return 0;
    if (logged && (port->log_len + logged > port->log_cap)) {
        while (port->log_len + logged > port->log_cap)
            if (pin_room(port) != 0)
                return 0;
    }
    /* Advance once up front: a failure leaves everything as it was. The per-pin
       set_input calls then find the plant there already, as in Python. */
    if (to_plant && fg_advance(p, cycle) != FG_OK)
        return 0;
    for (int pin = 0; pin < FG_PINS; pin++) {
        uint32_t bit = 1u << pin;
        if (!(outputs & bit))
            continue;
        int level = (new_odr & bit) != 0;
        if (port->sink[pin] >= 0)
            fg_set_input(p, (uint32_t)port->sink[pin], level ? port->high[pin] : port->low[pin],
                         cycle);
        if (port->observed & bit) {
            port->log_cycles[port->log_len] = cycle;
            port->log_changes[port->log_len] = (uint32_t)pin | ((uint32_t)level << 8);
            port->log_len++;
        }
    }
    port->driven_odr = new_odr;
    port->odr = new_odr;
    port->dirty = 1;
    return 1;
}

static int serve_write(fg_cpu *c, fg_port *port, uint32_t address, uint32_t register_offset,
                       uint32_t value)
{
    uint32_t new_odr;
    if (register_offset == GPIO_BSRR)
        new_odr = ((port->odr | (value & 0xFFFFu)) & ~(value >> 16)) & 0xFFFFu;
    else
        new_odr = value & 0xFFFFu;
    int64_t cycle = fg_cycle_of_access(c, address, 1, value);
    if (cycle < 0 || !drive(port, new_odr, (uint64_t)cycle))
        return 0;
    if (register_offset == GPIO_BSRR) {
        port->bsrr = value;
        port->bsrr_written = 1;
    }
    return 1;
}

uint64_t fg_mmio_read(void *uc, uint64_t offset, unsigned size, void *user)
{
    fg_region *region = user;
    return region->py_read(uc, offset, size, NULL);
}

void fg_mmio_write(void *uc, uint64_t offset, unsigned size, uint64_t value, void *user)
{
    fg_region *region = user;
    fg_cpu *c = region->cpu;
    fg_port *port = region->ports[(offset >> 10) & (FG_PORTS_PER_PAGE - 1)];
    uint32_t register_offset = (uint32_t)offset & 0x3FFu;
    if (port != NULL && port->ok && !*c->replay_flag && size == 4 &&
        (register_offset == GPIO_BSRR || register_offset == GPIO_ODR)) {
        uint32_t address = (uint32_t)(region->page + offset);
        if (serve_write(c, port, address, register_offset, (uint32_t)value)) {
            c->native_accesses++;
            return;
        }
    }
    c->python_accesses++;
    region->py_write(uc, offset, size, value, NULL);
}
