/*
 * One ZOH synchronisation of a piecewise-linear plant with affine events, in C
 * (cosim/analog/solvers/zoh_native.py calls it; ZohSolver.advance_quiet in numpy is the
 * reference).
 *
 * advance(stacked, samples, x0, u, table, out, cd, y) computes the states at the scan's sample
 * offsets from the cached stacked matrices M(k h / samples) = [Phi - I, Gamma] (one block
 * of n rows of n + m per sample), x_k = x0 + M_k [x0; u], and evaluates every affine event
 * at x0 and at each x_k with the crossing rule of cosim/analog/solvers/events.py. It
 * returns 0 with the end state in ``out`` when nothing crosses, 1 when something does
 * (``out`` is then meaningless and Python locates the crossing from x0 on its own path).
 * With p > 0 rows of cd = [C D] (``y`` of p doubles; both may be empty), a quiet step also
 * gives the outputs C x_end + D u in ``y``, summed left to right.
 *
 * The event values are the bits of AffineEvent.expression (zero coefficients skipped, the
 * terms summed left to right, the offset last, the larger row kept), so a crossing is
 * seen exactly where the Python scan sees it for the same states. The states themselves
 * are summed left to right without fused multiply-adds (-ffp-contract=off); numpy's
 * matrix product may order its sums differently, so they agree with the reference to
 * the last bits, not bit for bit. Time is not an input here: the caller picks M by the
 * interval length.
 *
 * The table (float64): n_events, then per event its direction (+1, -1, 0) and its row
 * count, then per row n + m coefficients (states, then inputs) and the offset.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#define ZS_MAX_STATES 32
#define ZS_MAX_INPUTS 8
#define ZS_MAX_EVENTS 16
#define ZS_MAX_OUTPUTS 64

/* One event's value at state x and input u: the largest of its rows. */
static double event_value(const double *rows, long n_rows, long n, long m,
                          const double *x, const double *u)
{
    double best = 0.0;
    for (long r = 0; r < n_rows; r++) {
        const double *row = rows + r * (n + m + 1);
        double acc = 0.0;
        int first = 1;
        for (long j = 0; j < n + m; j++) {
            double c = row[j];
            if (c == 0.0)
                continue;  /* the expression leaves zero terms out */
            double v = j < n ? x[j] : u[j - n];
            double product = c * v;
            acc = first ? product : acc + product;
            first = 0;
        }
        double offset = row[n + m];
        if (offset != 0.0 || first)
            acc = first ? offset : acc + offset;
        if (r == 0 || acc > best)  /* Python's max keeps the first of equal values */
            best = acc;
    }
    return best;
}

static int crossed(int direction, double before, double after)
{
    if (direction >= 0 && before < 0.0 && 0.0 <= after)
        return 1;
    return direction <= 0 && before > 0.0 && 0.0 >= after;
}

/* The step shared by advance and advance_list: -1 with an exception set, 0 quiet (out:
 * the end state, y: its p outputs), 1 a crossing. */
static int step_core(Py_buffer stacked, Py_ssize_t samples, Py_buffer x0b, Py_buffer ub,
                     Py_buffer table, Py_buffer out, Py_buffer cd, double *y, long p)
{
    int result = -1;
    long n = (long)(x0b.len / (Py_ssize_t)sizeof(double));
    long m = (long)(ub.len / (Py_ssize_t)sizeof(double));
    const double *x0 = x0b.buf, *u = ub.buf, *s = stacked.buf, *t = table.buf;
    double *x_end = out.buf;
    long table_len = (long)(table.len / (Py_ssize_t)sizeof(double));
    if (n < 1 || n > ZS_MAX_STATES || m > ZS_MAX_INPUTS || samples < 1
        || stacked.len != (Py_ssize_t)(samples * n * (n + m) * sizeof(double))
        || out.len != x0b.len || table_len < 1
        || cd.len != (Py_ssize_t)(p * (n + m) * (long)sizeof(double))) {
        PyErr_SetString(PyExc_ValueError, "zohscan.advance: inconsistent sizes");
        goto done;
    }
    long n_events = (long)t[0];
    const double *rows[ZS_MAX_EVENTS];
    long n_rows[ZS_MAX_EVENTS];
    int directions[ZS_MAX_EVENTS];
    double g[ZS_MAX_EVENTS];
    long at = 1;
    if (n_events < 0 || n_events > ZS_MAX_EVENTS) {
        PyErr_SetString(PyExc_ValueError, "zohscan.advance: too many events");
        goto done;
    }
    for (long e = 0; e < n_events; e++) {
        if (at + 2 > table_len) {
            PyErr_SetString(PyExc_ValueError, "zohscan.advance: short event table");
            goto done;
        }
        directions[e] = (int)t[at];
        n_rows[e] = (long)t[at + 1];
        rows[e] = t + at + 2;
        at += 2 + n_rows[e] * (n + m + 1);
        if (n_rows[e] < 1 || at > table_len) {
            PyErr_SetString(PyExc_ValueError, "zohscan.advance: short event table");
            goto done;
        }
        g[e] = event_value(rows[e], n_rows[e], n, m, x0, u);
    }
    double z[ZS_MAX_STATES + ZS_MAX_INPUTS], x[ZS_MAX_STATES];
    for (long j = 0; j < n; j++)
        z[j] = x0[j];
    for (long j = 0; j < m; j++)
        z[n + j] = u[j];
    long crossing = 0;
    for (Py_ssize_t k = 0; k < samples && !crossing; k++) {
        const double *block = s + k * n * (n + m);
        for (long i = 0; i < n; i++) {
            const double *row = block + i * (n + m);
            double change = row[0] * z[0];
            for (long j = 1; j < n + m; j++)
                change += row[j] * z[j];
            x[i] = x0[i] + change;
        }
        for (long e = 0; e < n_events; e++) {
            double h = event_value(rows[e], n_rows[e], n, m, x, u);
            if (crossed(directions[e], g[e], h))
                crossing = 1;
            g[e] = h;
        }
    }
    if (!crossing) {
        for (long i = 0; i < n; i++)
            x_end[i] = z[i] = x[i];
        const double *c = cd.buf;
        for (long i = 0; i < p; i++) {
            const double *row = c + i * (n + m);
            double sum = row[0] * z[0];
            for (long j = 1; j < n + m; j++)
                sum += row[j] * z[j];
            y[i] = sum;
        }
    }
    result = (int)crossing;
done:
    return result;
}

static void release_step(Py_buffer *stacked, Py_buffer *x0b, Py_buffer *ub,
                         Py_buffer *table, Py_buffer *out, Py_buffer *cd)
{
    PyBuffer_Release(stacked);
    PyBuffer_Release(x0b);
    PyBuffer_Release(ub);
    PyBuffer_Release(table);
    PyBuffer_Release(out);
    PyBuffer_Release(cd);
}

static PyObject *zs_advance(PyObject *self, PyObject *args)
{
    Py_buffer stacked, x0b, ub, table, out, cd, yb;
    Py_ssize_t samples;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*ny*y*y*w*y*w*", &stacked, &samples, &x0b, &ub, &table,
                          &out, &cd, &yb))
        return NULL;
    int status = step_core(stacked, samples, x0b, ub, table, out, cd, yb.buf,
                           (long)(yb.len / (Py_ssize_t)sizeof(double)));
    release_step(&stacked, &x0b, &ub, &table, &out, &cd);
    PyBuffer_Release(&yb);
    return status < 0 ? NULL : PyLong_FromLong(status);
}

/* As advance, with the outputs returned as a list of floats (the values y.tolist() gives
 * after advance): no y array to allocate and convert at each synchronisation. */
static PyObject *zs_advance_list(PyObject *self, PyObject *args)
{
    Py_buffer stacked, x0b, ub, table, out, cd;
    Py_ssize_t samples;
    double y[ZS_MAX_OUTPUTS];
    (void)self;
    if (!PyArg_ParseTuple(args, "y*ny*y*y*w*y*", &stacked, &samples, &x0b, &ub, &table,
                          &out, &cd))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t row_bytes = (x0b.len + ub.len);
    long p = row_bytes > 0 ? (long)(cd.len / row_bytes) : 0;
    if (p > ZS_MAX_OUTPUTS || row_bytes <= 0 || cd.len != p * row_bytes) {
        PyErr_SetString(PyExc_ValueError, "zohscan.advance_list: inconsistent sizes");
        goto done;
    }
    int status = step_core(stacked, samples, x0b, ub, table, out, cd, y, p);
    if (status < 0)
        goto done;
    if (status == 1) {
        result = PyLong_FromLong(1);
        goto done;
    }
    result = PyList_New(p);
    if (result == NULL)
        goto done;
    for (long i = 0; i < p; i++) {
        PyObject *value = PyFloat_FromDouble(y[i]);
        if (value == NULL) {
            Py_CLEAR(result);
            goto done;
        }
        PyList_SET_ITEM(result, i, value);
    }
done:
    release_step(&stacked, &x0b, &ub, &table, &out, &cd);
    return result;
}

/* Every event's value at (x, u): for tests comparing them with AffineEvent.value. */
static PyObject *zs_values(PyObject *self, PyObject *args)
{
    Py_buffer table, xb, ub, out;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*y*y*w*", &table, &xb, &ub, &out))
        return NULL;
    PyObject *result = NULL;
    long n = (long)(xb.len / (Py_ssize_t)sizeof(double));
    long m = (long)(ub.len / (Py_ssize_t)sizeof(double));
    const double *t = table.buf;
    long table_len = (long)(table.len / (Py_ssize_t)sizeof(double));
    long n_events = table_len > 0 ? (long)t[0] : -1;
    if (n_events < 0 || out.len != (Py_ssize_t)(n_events * sizeof(double))) {
        PyErr_SetString(PyExc_ValueError, "zohscan.values: inconsistent sizes");
        goto done;
    }
    long at = 1;
    for (long e = 0; e < n_events; e++) {
        long rows = at + 1 < table_len ? (long)t[at + 1] : 0;
        if (rows < 1 || at + 2 + rows * (n + m + 1) > table_len) {
            PyErr_SetString(PyExc_ValueError, "zohscan.values: short event table");
            goto done;
        }
        ((double *)out.buf)[e] = event_value(t + at + 2, rows, n, m, xb.buf, ub.buf);
        at += 2 + rows * (n + m + 1);
    }
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&table);
    PyBuffer_Release(&xb);
    PyBuffer_Release(&ub);
    PyBuffer_Release(&out);
    return result;
}

static PyMethodDef zs_methods[] = {
    {"values", zs_values, METH_VARARGS,
     "values(table, x, u, out): every event's value at (x, u) into out"},
    {"advance", zs_advance, METH_VARARGS,
     "advance(stacked, samples, x0, u, table, out, cd, y) -> 0 (out: end state, y: its "
     "outputs) or 1 (a crossing)"},
    {"advance_list", zs_advance_list, METH_VARARGS,
     "advance_list(stacked, samples, x0, u, table, out, cd) -> the end state's outputs as "
     "a list (out: the end state) or 1 (a crossing)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef zs_module = {
    PyModuleDef_HEAD_INIT, "_zohscan",
    "One ZOH synchronisation of a piecewise-linear plant with its affine event scan.",
    -1, zs_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__zohscan(void) { return PyModule_Create(&zs_module); }
