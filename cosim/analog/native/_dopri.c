/*
 * Native DOPRI5 for small plants: the stepping loop of cosim.analog.solvers.dopri, the
 * event detection and location of cosim.analog.solvers.events, and the right-hand sides
 * and event functions of the plants that have a native kernel (the hybrid stepper).
 *
 * The Python code is the reference. Every expression here is the Python one, in the same
 * order (the tableau arrives from Python, zero weights skipped as the generated dp_step
 * skips them, sums left to right, pow and the libm sin/cos as Python's float operators
 * and math module call them), so both give the same bits; tests/analog/test_native_dopri.py
 * checks that. Build without floating-point contraction or fast-math (setup.py).
 *
 * One call integrates from the state's t to its t_bound, or to the first event: the
 * Python loop spent most of its time calling per step and per stage, not computing.
 * Plain shared library loaded with ctypes; the layouts are mirrored by
 * cosim.analog.native.
 */
#include <math.h>

#define MAX_STATES 8
#define MAX_EVENTS 4
#define MAX_PARAMS 32
#define STAGES 7            /* six stages and the first-same-as-last seventh */
#define MAX_ROOT_ITERATIONS 400

enum { KERNEL_STEPPER = 1 };
enum { RUN_REACHED = 0, RUN_EVENT = 1, RUN_FAILED = -1, RUN_BAD_MODEL = -2 };

typedef struct {
    double c[6];
    double a[6][6];
    double b[6];
    double e[STAGES];
    double p[STAGES][4];
    double safety, min_factor, max_factor, error_exponent;
} tableau_t;

typedef struct {
    int kernel;
    int n_states;
    int n_events;
    int directions[MAX_EVENTS];
    double params[MAX_PARAMS];
} model_t;

typedef struct {
    double t, t_bound, h_abs, max_step, rtol, event_tolerance_s;
    double y[MAX_STATES], f[MAX_STATES], g[MAX_EVENTS], atol[MAX_STATES];
    /* Set by a run that ends at an event: the step it was found in started at
       step_start_t; the event is number event_index at event_t, state event_y. */
    double step_start_t, event_t;
    double event_y[MAX_STATES];
    int event_index;
    int fresh;              /* a new integration: f and g at (t, y) still to compute */
    long steps, rejected;
} dopri_state_t;

/* ---- plant kernels ------------------------------------------------------------------ */

/* Stepper parameters (cosim.analog.models.stepper_motor.StepperMotor.native_kernel). */
enum { S_N, S_K, S_R, S_INV_L, S_DETENT, S_INV_J, S_VISCOUS, S_FRICTION_SIGNED, S_V_A, S_V_B,
       S_STUCK, S_DIRECTION, S_FRICTION };

static void stepper_rates(const double *p, const double *x, double *dx)
{
    double angle = x[0], speed = x[1], i_a = x[2], i_b = x[3];
    double electrical = p[S_N] * angle;
    double sin_e = sin(electrical), cos_e = cos(electrical);
    double k_speed = p[S_K] * speed;
    double di_a = (p[S_V_A] - p[S_R] * i_a + k_speed * sin_e) * p[S_INV_L];
    double di_b = (p[S_V_B] - p[S_R] * i_b - k_speed * cos_e) * p[S_INV_L];
    dx[0] = speed;
    dx[2] = di_a;
    dx[3] = di_b;
    if (p[S_STUCK] != 0.0) {
        dx[1] = 0.0;
        return;
    }
    double torque = p[S_K] * (i_b * cos_e - i_a * sin_e) - p[S_DETENT] * sin(4.0 * electrical);
    dx[1] = (torque - p[S_VISCOUS] * speed - p[S_FRICTION_SIGNED]) * p[S_INV_J];
}

static void stepper_events(const double *p, const double *x, double *g)
{
    g[0] = p[S_DIRECTION] * x[1];                       /* halt */
    if (p[S_DIRECTION] != 0.0) {
        g[1] = -p[S_FRICTION];                         /* release: a constant while turning */
    } else {
        double electrical = p[S_N] * x[0];
        double torque = p[S_K] * (x[3] * cos(electrical) - x[2] * sin(electrical))
                        - p[S_DETENT] * sin(4.0 * electrical);
        g[1] = fabs(torque) - p[S_FRICTION];
    }
}

static void rates(const model_t *m, double t, const double *x, double *dx)
{
    (void)t;   /* the kernels are autonomous */
    stepper_rates(m->params, x, dx);
}

static void events(const model_t *m, double t, const double *x, double *g)
{
    (void)t;
    stepper_events(m->params, x, g);
}

/* ---- Python's min and max: the first argument unless the second is smaller/larger --- */

static double py_min(double a, double b) { return b < a ? b : a; }
static double py_max(double a, double b) { return b > a ? b : a; }

/* ---- one DOPRI5 step (the generated dp_step) ----------------------------------------- */

/* sum over stages j < count of w[j] k[j][i], zero weights skipped, left to right */
static double combination(const double *w, int count, double k[STAGES][MAX_STATES], int i)
{
    double acc = 0.0;
    int first = 1;
    for (int j = 0; j < count; j++) {
        if (w[j] == 0.0)
            continue;
        double term = w[j] * k[j][i];
        acc = first ? term : acc + term;
        first = 0;
    }
    return acc;
}

/* y_new, the stages k (k[0] = f, k[6] = f at y_new) and the mean squared scaled error. */
static double dp_step(const tableau_t *tb, const model_t *m, double t, const double *y,
                      const double *f, double h, const double *atol, double rtol,
                      double *y_new, double k[STAGES][MAX_STATES])
{
    int n = m->n_states;
    double point[MAX_STATES];
    for (int i = 0; i < n; i++)
        k[0][i] = f[i];
    for (int s = 1; s < 6; s++) {
        for (int i = 0; i < n; i++)
            point[i] = y[i] + h * combination(tb->a[s], s, k, i);
        rates(m, t + tb->c[s] * h, point, k[s]);
    }
    for (int i = 0; i < n; i++)
        y_new[i] = y[i] + h * combination(tb->b, 6, k, i);
    rates(m, t + h, y_new, k[6]);
    double sum = 0.0;
    for (int i = 0; i < n; i++) {
        double scale = py_max(py_max(py_max(y[i], -y[i]), y_new[i]), -y_new[i]);
        double term = pow(h * combination(tb->e, STAGES, k, i) / (atol[i] + rtol * scale), 2.0);
        sum = i == 0 ? term : sum + term;
    }
    return sum / (double)n;
}

/* ---- dense output and event location ----------------------------------------------- */

typedef struct {
    double t_old, h;
    double y_old[MAX_STATES];
    double q[MAX_STATES][4];
} dense_t;

static void dense_setup(const tableau_t *tb, int n, double t_old, double h, const double *y_old,
                        double k[STAGES][MAX_STATES], dense_t *d)
{
    d->t_old = t_old;
    d->h = h;
    for (int i = 0; i < n; i++) {
        d->y_old[i] = y_old[i];
        for (int col = 0; col < 4; col++) {
            double acc = 0.0;
            int first = 1;
            for (int j = 0; j < STAGES; j++) {
                if (tb->p[j][col] == 0.0)
                    continue;
                double term = tb->p[j][col] * k[j][i];
                acc = first ? term : acc + term;
                first = 0;
            }
            d->q[i][col] = acc;
        }
    }
}

static void dense_at(const dense_t *d, int n, double t, double *x)
{
    double s = (t - d->t_old) / d->h;
    double hs = d->h * s;
    for (int i = 0; i < n; i++)
        x[i] = d->y_old[i] + hs * (d->q[i][0] + s * (d->q[i][1] + s * (d->q[i][2] + s * d->q[i][3])));
}

static int crossed(int direction, double before, double after)
{
    if (direction >= 0 && before < 0.0 && 0.0 <= after)
        return 1;
    return direction <= 0 && before > 0.0 && 0.0 >= after;
}

static double ulp(double x) { return nextafter(x, INFINITY) - x; }

/* The event function at offset (s) from the step start, the ends pinned (as in Python). */
static double pinned_event(const model_t *m, const dense_t *d, int index, double t_a,
                           double offset, double length, double g_a, double g_b)
{
    if (offset <= 0.0)
        return g_a;
    if (offset >= length)
        return g_b;
    double x[MAX_STATES], g[MAX_EVENTS];
    dense_at(d, m->n_states, t_a + offset, x);
    events(m, t_a + offset, x, g);
    return g[index];
}

/* cosim.analog.solvers.events.bracketed_crossing: Illinois regula falsi on (0, length)
   keeping the crossing bracketed, a bisection after two steps that did not halve it; the
   post-crossing end once the bracket is within tolerance. */
static double locate(const model_t *m, const dense_t *d, int index, double t_a, double length,
                     double g_a, double g_b, double time_tolerance_s)
{
    double tolerance = py_max(time_tolerance_s, 4.0 * ulp(fabs(t_a) + length));
    if (length <= tolerance)
        return length;
    int rising = g_a < 0.0;
    double a = 0.0, b = length, ga = g_a, gb = g_b;
    double margin = 0.5 * tolerance, width = b - a;
    int stalls = 0, side = 0;
    for (int it = 0; it < MAX_ROOT_ITERATIONS; it++) {
        if (width <= tolerance)
            break;
        double s;
        if (stalls >= 2) {
            s = a + 0.5 * width;
            stalls = 0;
        } else {
            s = a + width * (ga / (ga - gb));
        }
        s = py_min(py_max(s, a + margin), b - margin);
        double value = pinned_event(m, d, index, t_a, s, length, g_a, g_b);
        int past = rising ? value >= 0.0 : value <= 0.0;
        if (past) {
            b = s;
            gb = value;
            if (side > 0)
                ga *= 0.5;
            side = 1;
        } else {
            a = s;
            ga = value;
            if (side < 0)
                gb *= 0.5;
            side = -1;
        }
        double new_width = b - a;
        stalls = new_width > 0.5 * width ? stalls + 1 : 0;
        width = new_width;
    }
    return b;
}

/* ---- entry points ------------------------------------------------------------------- */

static int valid(const model_t *m)
{
    return m->kernel == KERNEL_STEPPER && m->n_states == 4 && m->n_events >= 0
           && m->n_events <= 2;
}

/* Steps from st->t to st->t_bound, or to the first event (Dopri5.step, then
   AdaptiveSolver._first_event and EventScanner.first_crossing). A fresh state first gets
   its derivatives and event values at (t, y), as a new Python integration does. */
int cosim_dopri_run(const tableau_t *tb, const model_t *m, dopri_state_t *st)
{
    if (!valid(m))
        return RUN_BAD_MODEL;
    int n = m->n_states, ne = m->n_events;
    if (st->fresh) {
        rates(m, st->t, st->y, st->f);
        if (ne > 0)
            events(m, st->t, st->y, st->g);
        st->fresh = 0;
    }
    double k[STAGES][MAX_STATES], y_new[MAX_STATES], g_new[MAX_EVENTS];
    while (st->t < st->t_bound) {
        double t = st->t;
        double min_step = 10.0 * fabs(nextafter(t, INFINITY) - t);
        double h_abs = py_min(py_max(st->h_abs, min_step), st->max_step);
        double h, t_new;
        int rejected = 0;
        for (;;) {
            if (h_abs < min_step)
                return RUN_FAILED;
            t_new = t + h_abs;
            int clipped = t_new > st->t_bound;
            if (clipped)
                t_new = st->t_bound;
            h = t_new - t;
            double error = sqrt(dp_step(tb, m, t, st->y, st->f, h, st->atol, st->rtol, y_new, k));
            if (error < 1.0) {
                double factor = error == 0.0 ? tb->max_factor
                    : py_min(tb->max_factor, tb->safety * pow(error, tb->error_exponent));
                if (rejected)
                    factor = py_min(1.0, factor);
                double next_h = fabs(h) * factor;
                st->h_abs = clipped && !rejected ? py_max(next_h, h_abs) : next_h;
                break;
            }
            h_abs = fabs(h) * py_max(tb->min_factor, tb->safety * pow(error, tb->error_exponent));
            rejected = 1;
            st->rejected++;
        }
        st->steps++;
        if (ne > 0) {
            events(m, t_new, y_new, g_new);
            int any = 0;
            for (int e = 0; e < ne; e++)
                any |= crossed(m->directions[e], st->g[e], g_new[e]);
            if (any) {
                dense_t d;
                dense_setup(tb, n, t, h, st->y, k, &d);
                double length = t_new - t, best = 0.0;
                int best_index = -1;
                for (int e = 0; e < ne; e++) {
                    if (!crossed(m->directions[e], st->g[e], g_new[e]))
                        continue;
                    double offset = locate(m, &d, e, t, length, st->g[e], g_new[e],
                                           st->event_tolerance_s);
                    if (best_index < 0 || offset < best) {
                        best = offset;
                        best_index = e;
                    }
                }
                st->step_start_t = t;
                st->event_index = best_index;
                if (best >= length) {
                    st->event_t = t_new;
                    for (int i = 0; i < n; i++)
                        st->event_y[i] = y_new[i];
                } else {
                    st->event_t = t + best;
                    dense_at(&d, n, t + best, st->event_y);
                }
                return RUN_EVENT;
            }
        }
        st->t = t_new;
        for (int i = 0; i < n; i++) {
            st->y[i] = y_new[i];
            st->f[i] = k[6][i];
        }
        for (int e = 0; e < ne; e++)
            st->g[e] = g_new[e];
    }
    return RUN_REACHED;
}
