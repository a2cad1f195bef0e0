/* cosim_loop.c: the communication steps of our co-simulation master (fmi/master.py) in C.
 *
 * rb_cosim_steps runs steps k_begin <= k < k_end of the master's fixed-step loop over FMI 2.0
 * co-simulation components that the master has instantiated and initialized (fmpy loaded their libraries:
 * each unit carries its fmi2Component and the addresses of its fmi2SetReal, fmi2DoStep and fmi2GetReal),
 * with the arithmetic of the master's Python loop, so that both give the same bits:
 *   t_k = t0 + k h, dt_k = min(h, t_end - t_k);
 *   Gauss-Seidel: unit by unit in the given order: setReal(its inputs <- y[source]), doStep(t_k, dt_k),
 *   getReal(its outputs -> y), so later units see this step's outputs;
 *   Jacobi: setReal of every unit, then doStep of every unit, then getReal of every unit;
 *   getReal reads every output on the last step when `full_last` (a row is recorded there), else only the
 *   fed outputs (those some input reads); after each step every value of y must be finite.
 * A status above fmi2Warning is a failure (as fmpy counts it): the loop stops there and fills loop->failure
 * (the unit's index, the call, the step, the status); a non-finite value of y stops it with unit -1.
 * Returns 0 when all steps ran, 1 on a failure. The FMUs' logger callbacks run inside the calls, as they
 * would from Python. Compiled with compiled.C_FLAGS (no FMA contraction) against fmpy's FMI 2.0 headers.
 */
#include <math.h>
#include <stddef.h>

#include "fmi2FunctionTypes.h"

typedef struct {
    fmi2Component component;
    fmi2SetRealTYPE *set_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    long long n_in, n_out, n_fed, out_start;    /* counts; y[out_start ...] are the unit's outputs */
    const fmi2ValueReference *in_vr, *out_vr, *fed_vr;
    const long long *in_src, *fed;              /* the y index of each input's source, of each fed output */
    double *in_values, *fed_values;             /* work space: n_in and n_fed values */
} rb_unit;

typedef struct {
    long long unit, call, step, status;
} rb_failure;

/* What stays the same from one call to the next: the units in stepping order, the times, y. */
typedef struct {
    const rb_unit *units;
    long long n_units, jacobi, n_y;
    double *y;
    double t0, h, t_end;
    rb_failure failure; /* filled when a call returns 1 */
} rb_loop;

enum { RB_SET_REAL, RB_DO_STEP, RB_GET_REAL, RB_NON_FINITE };

static int rb_failed(rb_failure *failure, long long unit, long long call, long long step, long long status) {
    failure->unit = unit;
    failure->call = call;
    failure->step = step;
    failure->status = status;
    return 1;
}

/* setReal of the unit's connected inputs from y (no call when it has none). */
static fmi2Status rb_put(const rb_unit *u, const double *y) {
    long long i;
    if (u->n_in == 0) return fmi2OK;
    for (i = 0; i < u->n_in; i++) u->in_values[i] = y[u->in_src[i]];
    return u->set_real(u->component, u->in_vr, (size_t)u->n_in, u->in_values);
}

/* getReal of every output straight into y, or of the fed outputs only (no call when none is fed). */
static fmi2Status rb_get(const rb_unit *u, double *y, int every_output) {
    fmi2Status status;
    long long i;
    if (every_output) return u->get_real(u->component, u->out_vr, (size_t)u->n_out, y + u->out_start);
    if (u->n_fed == 0) return fmi2OK;
    status = u->get_real(u->component, u->fed_vr, (size_t)u->n_fed, u->fed_values);
    if (status <= fmi2Warning)
        for (i = 0; i < u->n_fed; i++) y[u->fed[i]] = u->fed_values[i];
    return status;
}

/* The call `call` (RB_SET_REAL, RB_DO_STEP or RB_GET_REAL) of one unit in step (t, dt). */
static fmi2Status rb_call(const rb_unit *u, long long call, double *y, double t, double dt, int every_output) {
    switch (call) {
        case RB_SET_REAL: return rb_put(u, y);
        case RB_DO_STEP: return u->do_step(u->component, t, dt, fmi2True);
        default: return rb_get(u, y, every_output);
    }
}

int rb_cosim_steps(rb_loop *loop, long long k_begin, long long k_end, int full_last) {
    const long long n = loop->n_units;
    long long k, j, i;
    fmi2Status s;
    for (k = k_begin; k < k_end; k++) {
        double t = loop->t0 + (double)k * loop->h;
        double dt = loop->t_end - t < loop->h ? loop->t_end - t : loop->h;
        int every_output = full_last && k + 1 == k_end;
        for (j = 0; j < 3 * n; j++) { /* Jacobi: each call for all units in turn; Gauss-Seidel: each unit's 3 calls */
            long long call = loop->jacobi ? j / n : j % 3;
            i = loop->jacobi ? j % n : j / 3;
            if ((s = rb_call(&loop->units[i], call, loop->y, t, dt, every_output)) > fmi2Warning)
                return rb_failed(&loop->failure, i, call, k, s);
        }
        for (i = 0; i < loop->n_y; i++)
            if (!isfinite(loop->y[i])) return rb_failed(&loop->failure, -1, RB_NON_FINITE, k, 0);
    }
    return 0;
}
