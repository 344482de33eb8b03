/*
 * The ZOH step and affine event scan of one synchronisation, in plain C: included by
 * _zohscan.c (the Python extension, ZohSolver's native quiet step) and by
 * cosim/sync/_zohturn.c (the native plant runner), so both compute the same bits from
 * the same inputs. Compile with -ffp-contract=off: the sums must round as written.
 *
 * zoh_step(stacked, samples, n, m, x0, u, table, table_len, x_end, cd, p, y) computes the
 * states at the scan's samples, x_k = x0 + M_k [x0; u] with the stacked matrices
 * M_k = [Phi - I, Gamma] (n rows of n + m per sample), and evaluates every affine event of
 * the table at x0 and at each x_k with the crossing rule of
 * cosim/analog/solvers/events.py. 0: nothing crosses, x_end holds the end state and y its
 * p outputs C x_end + D u (cd = [C D], p rows); 1: a crossing (x_end, y meaningless);
 * ZOH_STEP_BAD_SIZES, ZOH_STEP_BAD_TABLE: inconsistent arguments.
 *
 * The table (float64): n_events, then per event its direction (+1, -1, 0) and its row
 * count, then per row n + m coefficients (states, then inputs) and the offset.
 */
#ifndef COSIM_ZOH_STEP_H
#define COSIM_ZOH_STEP_H

#define ZS_MAX_STATES 32
#define ZS_MAX_INPUTS 8
#define ZS_MAX_EVENTS 16
#define ZS_MAX_OUTPUTS 64

#define ZOH_STEP_BAD_SIZES (-1)
#define ZOH_STEP_BAD_TABLE (-2)
#define ZOH_STEP_TOO_MANY_EVENTS (-3)

/* One event's value at state x and input u: the largest of its rows. The value is the
   bits of AffineEvent.expression (zero coefficients skipped, the terms summed left to
   right, the offset last, the larger row kept). */
static double zoh_event_value(const double *rows, long n_rows, long n, long m,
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

static int zoh_crossed(int direction, double before, double after)
{
    if (direction >= 0 && before < 0.0 && 0.0 <= after)
        return 1;
    return direction <= 0 && before > 0.0 && 0.0 >= after;
}

static int zoh_step(const double *s, long samples, long n, long m, const double *x0,
                    const double *u, const double *t, long table_len, double *x_end,
                    const double *c, long p, double *y)
{
    if (n < 1 || n > ZS_MAX_STATES || m < 0 || m > ZS_MAX_INPUTS || samples < 1
        || table_len < 1 || p < 0 || p > ZS_MAX_OUTPUTS)
        return ZOH_STEP_BAD_SIZES;
    long n_events = (long)t[0];
    const double *rows[ZS_MAX_EVENTS];
    long n_rows[ZS_MAX_EVENTS];
    int directions[ZS_MAX_EVENTS];
    double g[ZS_MAX_EVENTS];
    long at = 1;
    if (n_events < 0 || n_events > ZS_MAX_EVENTS)
        return ZOH_STEP_TOO_MANY_EVENTS;
    for (long e = 0; e < n_events; e++) {
        if (at + 2 > table_len)
            return ZOH_STEP_BAD_TABLE;
        directions[e] = (int)t[at];
        n_rows[e] = (long)t[at + 1];
        rows[e] = t + at + 2;
        at += 2 + n_rows[e] * (n + m + 1);
        if (n_rows[e] < 1 || at > table_len)
            return ZOH_STEP_BAD_TABLE;
        g[e] = zoh_event_value(rows[e], n_rows[e], n, m, x0, u);
    }
    double z[ZS_MAX_STATES + ZS_MAX_INPUTS], x[ZS_MAX_STATES];
    for (long j = 0; j < n; j++)
        z[j] = x0[j];
    for (long j = 0; j < m; j++)
        z[n + j] = u[j];
    long crossing = 0;
    for (long k = 0; k < samples && !crossing; k++) {
        const double *block = s + k * n * (n + m);
        for (long i = 0; i < n; i++) {
            const double *row = block + i * (n + m);
            double change = row[0] * z[0];
            for (long j = 1; j < n + m; j++)
                change += row[j] * z[j];
            x[i] = x0[i] + change;
        }
        for (long e = 0; e < n_events; e++) {
            double h = zoh_event_value(rows[e], n_rows[e], n, m, x, u);
            if (zoh_crossed(directions[e], g[e], h))
                crossing = 1;
            g[e] = h;
        }
    }
    if (!crossing) {
        for (long i = 0; i < n; i++)
            x_end[i] = z[i] = x[i];
        for (long i = 0; i < p; i++) {
            const double *row = c + i * (n + m);
            double sum = row[0] * z[0];
            for (long j = 1; j < n + m; j++)
                sum += row[j] * z[j];
            y[i] = sum;
        }
    }
    return (int)crossing;
}

#endif
