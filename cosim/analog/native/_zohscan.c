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

#include "zoh_step.h"

/* The step shared by advance and advance_list (zoh_step.h): -1 with an exception set,
 * 0 quiet (out: the end state, y: its p outputs), 1 a crossing. */
static int step_core(Py_buffer stacked, Py_ssize_t samples, Py_buffer x0b, Py_buffer ub,
                     Py_buffer table, Py_buffer out, Py_buffer cd, double *y, long p)
{
    long n = (long)(x0b.len / (Py_ssize_t)sizeof(double));
    long m = (long)(ub.len / (Py_ssize_t)sizeof(double));
    long table_len = (long)(table.len / (Py_ssize_t)sizeof(double));
    if (n < 1 || n > ZS_MAX_STATES || m > ZS_MAX_INPUTS || samples < 1
        || stacked.len != (Py_ssize_t)(samples * n * (n + m) * sizeof(double))
        || out.len != x0b.len || table_len < 1
        || cd.len != (Py_ssize_t)(p * (n + m) * (long)sizeof(double))) {
        PyErr_SetString(PyExc_ValueError, "zohscan.advance: inconsistent sizes");
        return -1;
    }
    int status = zoh_step(stacked.buf, (long)samples, n, m, x0b.buf, ub.buf, table.buf,
                          table_len, out.buf, cd.buf, p, y);
    if (status == ZOH_STEP_TOO_MANY_EVENTS) {
        PyErr_SetString(PyExc_ValueError, "zohscan.advance: too many events");
        return -1;
    }
    if (status < 0) {
        PyErr_SetString(PyExc_ValueError, status == ZOH_STEP_BAD_TABLE
                        ? "zohscan.advance: short event table"
                        : "zohscan.advance: inconsistent sizes");
        return -1;
    }
    return status;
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
        ((double *)out.buf)[e] = zoh_event_value(t + at + 2, rows, n, m, xb.buf, ub.buf);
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
