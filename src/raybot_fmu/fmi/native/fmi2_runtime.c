/* fmi2_runtime.c: the one FMI 2.0 co-simulation runtime of every native raybot_fmu FMU.
 *
 * Included once, last, by each FMU's generated <Model>.c after it has defined `RB_MODEL` (see
 * native_model.h). Everything here is static except the fmi2* entry points, so two FMUs loaded into
 * one process share no symbol.
 *
 * States: instantiated -> (enterInitializationMode) initialization -> (exitInitializationMode, which
 * calls configure) stepping -> (terminate) terminated; reset returns to instantiated with the start
 * values. A refused call (wrong state, unknown value reference, a value that cannot be set, a non-finite
 * value, a bad step, parameters that configure rejects, a foreign FMU state) returns fmi2Error with a log
 * line and changes nothing: the instance stays usable, so there is no error state; nothing after
 * fmi2Instantiate allocates except fmi2GetFMUstate (refused if out of memory), so none is fatal either.
 * doStep(t, H) splits H into n = ceil(H / h_max - 1e-9) equal internal steps on copies of the state: a non-finite result is
 * fmi2Discard (state kept), a step that stopped at its iteration limit is committed with fmi2Warning.
 * FMU states are flat buffers (see the state section) checked before use.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#define RB_MAX_SUBSTEPS 100000.0
#define RB_TIME_TOLERANCE 1e-9
#define RB_STATE_MAGIC 0x52424d53u /* "RBMS" */
#define RB_STATE_VERSION 1u

typedef enum { RB_INSTANTIATED, RB_INITIALIZATION, RB_STEPPING, RB_TERMINATED } rb_phase;

static const char *const rb_phase_names[] = {"instantiated", "initialization mode", "stepping", "terminated"};

/* Log categories: discarded steps and errors are always reported; the others when logging is on and
 * their category is enabled. */
static const char *const rb_categories[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                            "logStatusFatal", "logAll"};
#define RB_N_CATEGORIES 5

typedef struct {
    fmi2CallbackFunctions callbacks;
    char *instance_name;
    int logging_on;
    int category_on[RB_N_CATEGORIES];
    rb_phase phase;
    double time, h_max;
    fmi2Status last_step;
    double *p, *u, *y, *x, *c;          /* the instance's values */
    double *x_work, *x_next, *y_next, *c_next; /* configure and doStep work on these */
    double status[2];
    double h_max_next;
    const double **arg;
    double **res;
    long long *iw;
    double *w;
    int mem_configure, mem_step;
} rb_instance;

/* --- logging ------------------------------------------------------------------------------------ */

static int rb_category_of(fmi2Status status) {
    switch (status) {
        case fmi2Warning: return 0;
        case fmi2Discard: return 1;
        case fmi2Error: return 2;
        case fmi2Fatal: return 3;
        default: return 4;
    }
}

static void rb_log(rb_instance *inst, fmi2Status status, const char *call, const char *format, ...) {
    char message[1024];
    int category = rb_category_of(status);
    int offset;
    va_list args;
    if (status < fmi2Discard && !(inst->logging_on && inst->category_on[category])) return;
    offset = snprintf(message, sizeof message, "%s: ", call);
    va_start(args, format);
    vsnprintf(message + offset, sizeof message - (size_t)offset, format, args);
    va_end(args);
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->instance_name, status,
                           rb_categories[category], message);
}

/* --- guards --------------------------------------------------------------------------------------- */

/* fmi2OK if the instance is in one of the phases of the bit mask `allowed`, else fmi2Error (logged). */
#define RB_IN(phase) (1u << (phase))
static fmi2Status rb_check_phase(rb_instance *inst, const char *call, unsigned allowed) {
    if (allowed & RB_IN(inst->phase)) return fmi2OK;
    rb_log(inst, fmi2Error, call, "not allowed in state %s", rb_phase_names[inst->phase]);
    return fmi2Error;
}

#define RB_ANY (RB_IN(RB_INSTANTIATED) | RB_IN(RB_INITIALIZATION) | RB_IN(RB_STEPPING) | RB_IN(RB_TERMINATED))
#define RB_READABLE (RB_IN(RB_INITIALIZATION) | RB_IN(RB_STEPPING) | RB_IN(RB_TERMINATED))

static const rb_variable *rb_variable_of(rb_instance *inst, const char *call, fmi2ValueReference vr) {
    if (vr < (fmi2ValueReference)RB_MODEL.n_variables) return &RB_MODEL.variables[vr];
    rb_log(inst, fmi2Error, call, "unknown value reference %u (%s has %d variables, 0 to %d)", (unsigned)vr,
           RB_MODEL.model_name, RB_MODEL.n_variables, RB_MODEL.n_variables - 1);
    return NULL;
}

static double *rb_value_of(rb_instance *inst, const rb_variable *v) {
    return v->kind == RB_PARAMETER ? &inst->p[v->offset] : v->kind == RB_INPUT ? &inst->u[v->offset]
                                                                                  : &inst->y[v->offset];
}

/* The index of the first NaN or infinite value, or -1. A double is not finite when its 11 exponent bits are all
 * ones; adding 1 at the lowest exponent bit then carries into the sign bit. So one branch-free pass over all
 * values (which the compiler vectorizes) decides, and only a value that is not finite costs the search for it. */
static int rb_first_non_finite(const double *values, int n) {
    uint64_t bits, any = 0;
    int i;
    for (i = 0; i < n; i++) {
        memcpy(&bits, &values[i], sizeof bits);
        any |= (bits & UINT64_C(0x7ff0000000000000)) + UINT64_C(0x0010000000000000);
    }
    if (!(any >> 63)) return -1;
    for (i = 0; i < n; i++)
        if (!isfinite(values[i])) return i;
    return -1;
}

/* The name of the variable at `offset` of kind `kind` (the variable tables are small). */
static const char *rb_name_of(rb_kind kind, int offset) {
    int i;
    for (i = 0; i < RB_MODEL.n_variables; i++)
        if (RB_MODEL.variables[i].kind == kind && RB_MODEL.variables[i].offset == offset)
            return RB_MODEL.variables[i].name;
    return "?";
}

/* --- values --------------------------------------------------------------------------------------- */

static void rb_start_values(rb_instance *inst) {
    int i;
    for (i = 0; i < RB_MODEL.n_variables; i++) *rb_value_of(inst, &RB_MODEL.variables[i]) = RB_MODEL.variables[i].start;
    for (i = 0; i < RB_MODEL.n_x; i++) inst->x[i] = 0.0;
    for (i = 0; i < RB_MODEL.n_c; i++) inst->c[i] = 0.0;
    inst->phase = RB_INSTANTIATED;
    inst->time = 0.0;
    inst->h_max = INFINITY;
    inst->last_step = fmi2OK;
}

static void *rb_alloc(rb_instance *inst, long long n, size_t size) {
    return inst->callbacks.allocateMemory((size_t)(n > 0 ? n : 1), size);
}

static void rb_free_buffers(rb_instance *inst) {
    void *buffers[] = {inst->p, inst->u, inst->y, inst->x, inst->c, inst->x_work, inst->x_next, inst->y_next, inst->c_next,
                       (void *)inst->arg, inst->res, inst->iw, inst->w};
    size_t i;
    for (i = 0; i < sizeof buffers / sizeof buffers[0]; i++)
        if (buffers[i]) inst->callbacks.freeMemory(buffers[i]);
}

/* Work space for the larger of the two Functions' needs; 0 on failure. */
static int rb_alloc_buffers(rb_instance *inst) {
    long long n_arg[2], n_res[2], n_iw[2], n_w[2];
    RB_MODEL.configure.work(&n_arg[0], &n_res[0], &n_iw[0], &n_w[0]);
    RB_MODEL.step.work(&n_arg[1], &n_res[1], &n_iw[1], &n_w[1]);
    inst->p = rb_alloc(inst, RB_MODEL.n_p, sizeof(double));
    inst->u = rb_alloc(inst, RB_MODEL.n_u, sizeof(double));
    inst->y = rb_alloc(inst, RB_MODEL.n_y, sizeof(double));
    inst->x = rb_alloc(inst, RB_MODEL.n_x, sizeof(double));
    inst->c = rb_alloc(inst, RB_MODEL.n_c, sizeof(double));
    inst->x_work = rb_alloc(inst, RB_MODEL.n_x, sizeof(double));
    inst->x_next = rb_alloc(inst, RB_MODEL.n_x, sizeof(double));
    inst->y_next = rb_alloc(inst, RB_MODEL.n_y, sizeof(double));
    inst->c_next = rb_alloc(inst, RB_MODEL.n_c, sizeof(double));
    inst->arg = rb_alloc(inst, n_arg[0] > n_arg[1] ? n_arg[0] : n_arg[1], sizeof(double *));
    inst->res = rb_alloc(inst, n_res[0] > n_res[1] ? n_res[0] : n_res[1], sizeof(double *));
    inst->iw = rb_alloc(inst, n_iw[0] > n_iw[1] ? n_iw[0] : n_iw[1], sizeof(long long));
    inst->w = rb_alloc(inst, n_w[0] > n_w[1] ? n_w[0] : n_w[1], sizeof(double));
    return inst->p && inst->u && inst->y && inst->x && inst->c && inst->x_work && inst->x_next && inst->y_next && inst->c_next &&
           inst->arg && inst->res && inst->iw && inst->w;
}

/* --- life cycle ----------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    rb_instance *inst;
    const char *problem = NULL;
    int i;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (!instanceName || !*instanceName) problem = "missing instance name";
    else if (fmuType != fmi2CoSimulation) problem = "only co-simulation is supported, not model exchange";
    else if (!fmuGUID || strcmp(fmuGUID, RB_MODEL.guid) != 0) problem = "GUID differs from this FMU's";
    if (problem) {
        char message[512];
        snprintf(message, sizeof message, "fmi2Instantiate: refused: %s (%s, GUID %s)", problem, RB_MODEL.model_name,
                 RB_MODEL.guid);
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                          "logStatusError", message);
        return NULL;
    }
    inst = functions->allocateMemory(1, sizeof(rb_instance));
    if (!inst) return NULL;
    inst->callbacks = *functions;
    inst->instance_name = functions->allocateMemory(strlen(instanceName) + 1, 1);
    if (!inst->instance_name) {
        functions->freeMemory(inst);
        return NULL;
    }
    strcpy(inst->instance_name, instanceName);
    inst->logging_on = loggingOn ? 1 : 0;
    for (i = 0; i < RB_N_CATEGORIES; i++) inst->category_on[i] = 1;
    if (!rb_alloc_buffers(inst)) {
        rb_log(inst, fmi2Fatal, "fmi2Instantiate", "out of memory");
        rb_free_buffers(inst);
        functions->freeMemory(inst->instance_name);
        functions->freeMemory(inst);
        return NULL;
    }
    RB_MODEL.configure.incref();
    RB_MODEL.step.incref();
    inst->mem_configure = RB_MODEL.configure.checkout();
    inst->mem_step = RB_MODEL.step.checkout();
    rb_start_values(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    rb_instance *inst = c;
    fmi2CallbackFreeMemory free_memory;
    if (!inst) return;
    RB_MODEL.configure.release(inst->mem_configure);
    RB_MODEL.step.release(inst->mem_step);
    RB_MODEL.configure.decref();
    RB_MODEL.step.decref();
    free_memory = inst->callbacks.freeMemory;
    rb_free_buffers(inst);
    free_memory(inst->instance_name);
    free_memory(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    rb_instance *inst = c;
    int on[RB_N_CATEGORIES];
    size_t i;
    int k;
    if (!inst || rb_check_phase(inst, "fmi2SetDebugLogging", RB_ANY) != fmi2OK) return fmi2Error;
    for (k = 0; k < RB_N_CATEGORIES; k++) on[k] = nCategories == 0;
    if (nCategories > 0 && !categories) {
        rb_log(inst, fmi2Error, "fmi2SetDebugLogging", "%u categories but no array of names", (unsigned)nCategories);
        return fmi2Error;
    }
    for (i = 0; i < nCategories; i++) {
        for (k = 0; k < RB_N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], rb_categories[k]) == 0) break;
        if (k == RB_N_CATEGORIES) {
            rb_log(inst, fmi2Error, "fmi2SetDebugLogging",
                   "unknown log category '%s' (known: logStatusWarning, logStatusDiscard, logStatusError, "
                   "logStatusFatal, logAll)", categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
        on[k] = 1;
    }
    if (on[4])
        for (k = 0; k < RB_N_CATEGORIES; k++) on[k] = 1;
    inst->logging_on = loggingOn ? 1 : 0;
    for (k = 0; k < RB_N_CATEGORIES; k++) inst->category_on[k] = on[k];
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    rb_instance *inst = c;
    (void)toleranceDefined;
    (void)tolerance;
    if (!inst || rb_check_phase(inst, "fmi2SetupExperiment", RB_IN(RB_INSTANTIATED)) != fmi2OK) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        rb_log(inst, fmi2Error, "fmi2SetupExperiment", "start time %g must be finite and the stop time %g not before it",
               startTime, stopTime);
        return fmi2Error;
    }
    inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    rb_instance *inst = c;
    if (!inst || rb_check_phase(inst, "fmi2EnterInitializationMode", RB_IN(RB_INSTANTIATED)) != fmi2OK)
        return fmi2Error;
    inst->phase = RB_INITIALIZATION;
    return fmi2OK;
}

/* configure(p): x0, y0, c, h_max; refused (nothing changed, still in initialization mode) when the
 * Function names an unusable parameter or gives non-finite values. */
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    rb_instance *inst = c;
    const char *call = "fmi2ExitInitializationMode";
    int code, bad;
    if (!inst || rb_check_phase(inst, call, RB_IN(RB_INITIALIZATION)) != fmi2OK) return fmi2Error;
    inst->arg[0] = inst->p;
    inst->res[0] = inst->x_next;
    inst->res[1] = inst->y_next;
    inst->res[2] = inst->c_next;
    inst->res[3] = &inst->h_max_next;
    inst->res[4] = inst->status;
    if (RB_MODEL.configure.eval(inst->arg, inst->res, inst->iw, inst->w, inst->mem_configure) != 0) {
        rb_log(inst, fmi2Error, call, "the configure function of %s failed", RB_MODEL.model_name);
        return fmi2Error;
    }
    code = (int)inst->status[0];
    if (inst->status[0] != 0.0) {
        if (code >= 1 && code <= RB_MODEL.n_p && inst->status[0] == (double)code)
            rb_log(inst, fmi2Error, call, "parameter '%s' = %.17g is unusable (refused by %s's configure)",
                   rb_name_of(RB_PARAMETER, code - 1), inst->p[code - 1], RB_MODEL.model_name);
        else
            rb_log(inst, fmi2Error, call, "%s's configure returned the unknown status code %g", RB_MODEL.model_name,
                   inst->status[0]);
        return fmi2Error;
    }
    if ((bad = rb_first_non_finite(inst->y_next, RB_MODEL.n_y)) >= 0) {
        rb_log(inst, fmi2Error, call, "initial output '%s' = %g is not finite", rb_name_of(RB_OUTPUT, bad),
               inst->y_next[bad]);
        return fmi2Error;
    }
    if (rb_first_non_finite(inst->x_next, RB_MODEL.n_x) >= 0 || rb_first_non_finite(inst->c_next, RB_MODEL.n_c) >= 0 ||
        !(inst->h_max_next > 0.0)) {
        rb_log(inst, fmi2Error, call, "%s's configure gave a non-finite initial state or constant, or the internal "
               "step %g is not positive", RB_MODEL.model_name, inst->h_max_next);
        return fmi2Error;
    }
    memcpy(inst->x, inst->x_next, sizeof(double) * (size_t)RB_MODEL.n_x);
    memcpy(inst->y, inst->y_next, sizeof(double) * (size_t)RB_MODEL.n_y);
    memcpy(inst->c, inst->c_next, sizeof(double) * (size_t)RB_MODEL.n_c);
    inst->h_max = inst->h_max_next;
    inst->phase = RB_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    rb_instance *inst = c;
    if (!inst || rb_check_phase(inst, "fmi2Terminate", RB_IN(RB_STEPPING)) != fmi2OK) return fmi2Error;
    inst->phase = RB_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    rb_instance *inst = c;
    if (!inst || rb_check_phase(inst, "fmi2Reset", RB_ANY) != fmi2OK) return fmi2Error;
    rb_start_values(inst);
    return fmi2OK;
}

/* --- variables ------------------------------------------------------------------------------------ */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    rb_instance *inst = c;
    const char *call = "fmi2GetReal";
    size_t i;
    if (!inst || rb_check_phase(inst, call, RB_READABLE) != fmi2OK) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        rb_log(inst, fmi2Error, call, "%u value references but no array", (unsigned)nvr);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++)
        if (!rb_variable_of(inst, call, vr[i])) return fmi2Error;
    for (i = 0; i < nvr; i++) value[i] = *rb_value_of(inst, &RB_MODEL.variables[vr[i]]);
    return fmi2OK;
}

/* Inputs can be set until terminate, parameters (fixed) only before exitInitializationMode, outputs never;
 * all values are checked (known, settable now, finite) before any is written. */
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    rb_instance *inst = c;
    const char *call = "fmi2SetReal";
    size_t i;
    if (!inst || rb_check_phase(inst, call, RB_IN(RB_INSTANTIATED) | RB_IN(RB_INITIALIZATION) | RB_IN(RB_STEPPING))
                     != fmi2OK)
        return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        rb_log(inst, fmi2Error, call, "%u value references but no array", (unsigned)nvr);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        const rb_variable *v = rb_variable_of(inst, call, vr[i]);
        if (!v) return fmi2Error;
        if (v->kind == RB_OUTPUT) {
            rb_log(inst, fmi2Error, call, "'%s' is an output and cannot be set (t = %g s)", v->name, inst->time);
            return fmi2Error;
        }
        if (v->kind == RB_PARAMETER && inst->phase == RB_STEPPING) {
            rb_log(inst, fmi2Error, call, "parameter '%s' is fixed: it can be set only before "
                   "fmi2ExitInitializationMode (t = %g s)", v->name, inst->time);
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            rb_log(inst, fmi2Error, call, "'%s' = %g refused: values must be finite (t = %g s)", v->name, value[i],
                   inst->time);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) *rb_value_of(inst, &RB_MODEL.variables[vr[i]]) = value[i];
    return fmi2OK;
}

/* There are only Real variables: a call naming any value reference is refused. */
static fmi2Status rb_no_variables(fmi2Component c, const char *call, const char *type, size_t nvr,
                                  const fmi2ValueReference vr[], unsigned allowed) {
    rb_instance *inst = c;
    if (!inst || rb_check_phase(inst, call, allowed) != fmi2OK) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr && vr[0] < (fmi2ValueReference)RB_MODEL.n_variables)
        rb_log(inst, fmi2Error, call, "value reference %u is the Real '%s'; %s has no %s variables", (unsigned)vr[0],
               RB_MODEL.variables[vr[0]].name, RB_MODEL.model_name, type);
    else
        rb_log(inst, fmi2Error, call, "%s has no %s variables", RB_MODEL.model_name, type);
    return fmi2Error;
}

#define RB_SETTABLE (RB_IN(RB_INSTANTIATED) | RB_IN(RB_INITIALIZATION) | RB_IN(RB_STEPPING))

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)value;
    return rb_no_variables(c, "fmi2GetInteger", "Integer", nvr, vr, RB_READABLE);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)value;
    return rb_no_variables(c, "fmi2GetBoolean", "Boolean", nvr, vr, RB_READABLE);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)value;
    return rb_no_variables(c, "fmi2GetString", "String", nvr, vr, RB_READABLE);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)value;
    return rb_no_variables(c, "fmi2SetInteger", "Integer", nvr, vr, RB_SETTABLE);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)value;
    return rb_no_variables(c, "fmi2SetBoolean", "Boolean", nvr, vr, RB_SETTABLE);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)value;
    return rb_no_variables(c, "fmi2SetString", "String", nvr, vr, RB_SETTABLE);
}

/* --- stepping ------------------------------------------------------------------------------------- */

/* The communication step [t, t + H] as n = ceil(H / h_max - 1e-9) equal internal steps of step(x, u, c, h),
 * on copies: committed only if every x+ and y is finite. */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    rb_instance *inst = c;
    const char *call = "fmi2DoStep";
    double q, h, residual = 0.0, *from, *to, *swap;
    long n, i;
    int bad, not_converged = 0;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst || rb_check_phase(inst, call, RB_IN(RB_STEPPING)) != fmi2OK) return fmi2Error;
    if (!(H > 0.0) || !isfinite(H)) {
        rb_log(inst, fmi2Error, call, "communication step %g at t = %g s refused: it must be positive and finite", H,
               inst->time);
        return fmi2Error;
    }
    if (!(fabs(t - inst->time) <= RB_TIME_TOLERANCE * fmax(1.0, fabs(inst->time)))) {
        rb_log(inst, fmi2Error, call, "step from t = %.17g s refused: the FMU is at t = %.17g s", t, inst->time);
        return fmi2Error;
    }
    q = H / inst->h_max;
    if (q > RB_MAX_SUBSTEPS) {
        rb_log(inst, fmi2Error, call, "communication step %g s at t = %g s refused: with the internal step h_max = %g s "
               "it needs more than %g internal steps", H, inst->time, inst->h_max, RB_MAX_SUBSTEPS);
        return fmi2Error;
    }
    n = (long)ceil(q - 1e-9);
    if (n < 1) n = 1;
    h = H / (double)n;
    /* internal step i reads `from` and writes `to`: the state inst->x stays as it is until every step is kept */
    from = inst->x;
    to = inst->x_next;
    for (i = 0; i < n; i++) {
        double now = t + (double)i * h;
        inst->arg[0] = from;
        inst->arg[1] = inst->u;
        inst->arg[2] = inst->c;
        inst->arg[3] = &h;
        inst->res[0] = to;
        inst->res[1] = inst->y_next;
        inst->res[2] = inst->status;
        if (RB_MODEL.step.eval(inst->arg, inst->res, inst->iw, inst->w, inst->mem_step) != 0) {
            rb_log(inst, fmi2Discard, call, "the step function failed at t = %g s; step discarded", now);
            inst->last_step = fmi2Discard;
            return fmi2Discard;
        }
        if (inst->status[0] == 1.0) {
            not_converged++;
            if (!(fabs(inst->status[1]) <= residual)) residual = fabs(inst->status[1]);
        } else if (inst->status[0] != 0.0) {
            rb_log(inst, fmi2Discard, call, "the step function returned the unknown status code %g at t = %g s; step "
                   "discarded", inst->status[0], now);
            inst->last_step = fmi2Discard;
            return fmi2Discard;
        }
        if ((bad = rb_first_non_finite(inst->y_next, RB_MODEL.n_y)) >= 0) {
            rb_log(inst, fmi2Discard, call, "output '%s' = %g at t = %g s is not finite; step discarded, state kept at "
                   "t = %g s", rb_name_of(RB_OUTPUT, bad), inst->y_next[bad], now + h, t);
            inst->last_step = fmi2Discard;
            return fmi2Discard;
        }
        if ((bad = rb_first_non_finite(to, RB_MODEL.n_x)) >= 0) {
            rb_log(inst, fmi2Discard, call, "state x[%d] = %g at t = %g s is not finite; step discarded, state kept at "
                   "t = %g s", bad, to[bad], now + h, t);
            inst->last_step = fmi2Discard;
            return fmi2Discard;
        }
        from = to;
        to = to == inst->x_next ? inst->x_work : inst->x_next;
    }
    /* keep the steps: the last buffer written becomes the state (and the state's buffer a work buffer) */
    inst->x_work = inst->x;
    inst->x_next = to;
    inst->x = from;
    swap = inst->y;
    inst->y = inst->y_next;
    inst->y_next = swap;
    inst->time = t + H;
    if (not_converged) {
        rb_log(inst, fmi2Warning, call, "the solver stopped at its iteration limit in %d of %ld internal steps of "
               "[%g, %g] s (largest residual %g); steps kept", not_converged, n, t, t + H, residual);
        inst->last_step = fmi2Warning;
        return fmi2Warning;
    }
    inst->last_step = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    rb_instance *inst = c;
    if (!inst) return fmi2Error;
    rb_log(inst, fmi2Error, "fmi2CancelStep", "no step is in progress: doStep runs to its end before it returns");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    rb_instance *inst = c;
    (void)vr, (void)order, (void)value;
    if (!inst) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    rb_log(inst, fmi2Error, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    rb_instance *inst = c;
    (void)vr, (void)order, (void)value;
    if (!inst) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    rb_log(inst, fmi2Error, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    rb_instance *inst = c;
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (!inst) return fmi2Error;
    rb_log(inst, fmi2Error, "fmi2GetDirectionalDerivative", "not supported (providesDirectionalDerivative is false)");
    return fmi2Error;
}

/* Status of the last doStep (always finished: no asynchronous steps); the last successful time; never
 * terminated by the FMU itself. Other status kinds are not available: fmi2Discard. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    rb_instance *inst = c;
    if (!inst || !value || rb_check_phase(inst, "fmi2GetStatus", RB_ANY) != fmi2OK) return fmi2Error;
    if (s != fmi2DoStepStatus) return fmi2Discard;
    *value = inst->last_step;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    rb_instance *inst = c;
    if (!inst || !value || rb_check_phase(inst, "fmi2GetRealStatus", RB_ANY) != fmi2OK) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    rb_instance *inst = c;
    (void)s, (void)value;
    if (!inst || rb_check_phase(inst, "fmi2GetIntegerStatus", RB_ANY) != fmi2OK) return fmi2Error;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    rb_instance *inst = c;
    if (!inst || !value || rb_check_phase(inst, "fmi2GetBooleanStatus", RB_ANY) != fmi2OK) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    rb_instance *inst = c;
    (void)s, (void)value;
    if (!inst || rb_check_phase(inst, "fmi2GetStringStatus", RB_ANY) != fmi2OK) return fmi2Error;
    return fmi2Discard;
}

/* --- FMU state ------------------------------------------------------------------------------------
 * One flat buffer serves fmi2FMUstate and its serialized form: a header of 32-bit words (magic, format
 * version, the low and high words of the FNV-1a hash of the GUID, n_p, n_u, n_y, n_x, n_c, the phase,
 * the last step status, padding) then the doubles time, h_max, x, u, y, p, c. Everything is checked
 * before a buffer is used: a foreign, truncated or corrupted one is refused and nothing changes. */

#define RB_HEADER_WORDS 12

typedef struct {
    size_t size;
    unsigned char bytes[1]; /* size bytes follow */
} rb_state;

static unsigned long long rb_identity(void) {
    unsigned long long h = 1469598103934665603ull;
    const unsigned char *s = (const unsigned char *)RB_MODEL.guid;
    while (*s) h = (h ^ *s++) * 1099511628211ull;
    return h;
}

static size_t rb_state_size(void) {
    return RB_HEADER_WORDS * sizeof(unsigned) +
           sizeof(double) * (size_t)(2 + RB_MODEL.n_x + RB_MODEL.n_u + RB_MODEL.n_y + RB_MODEL.n_p + RB_MODEL.n_c);
}

static void rb_header(const rb_instance *inst, unsigned header[RB_HEADER_WORDS]) {
    unsigned long long id = rb_identity();
    unsigned words[RB_HEADER_WORDS];
    words[0] = RB_STATE_MAGIC;
    words[1] = RB_STATE_VERSION;
    words[2] = (unsigned)(id & 0xffffffffu);
    words[3] = (unsigned)(id >> 32);
    words[4] = (unsigned)RB_MODEL.n_p;
    words[5] = (unsigned)RB_MODEL.n_u;
    words[6] = (unsigned)RB_MODEL.n_y;
    words[7] = (unsigned)RB_MODEL.n_x;
    words[8] = (unsigned)RB_MODEL.n_c;
    words[9] = inst ? (unsigned)inst->phase : 0u;
    words[10] = inst ? (unsigned)inst->last_step : 0u;
    words[11] = 0u;
    memcpy(header, words, sizeof words);
}

static void rb_write_state(const rb_instance *inst, unsigned char *out) {
    unsigned header[RB_HEADER_WORDS];
    double pair[2];
    rb_header(inst, header);
    memcpy(out, header, sizeof header);
    out += sizeof header;
    pair[0] = inst->time;
    pair[1] = inst->h_max;
    memcpy(out, pair, sizeof pair);
    out += sizeof pair;
#define RB_PUT(a, n) memcpy(out, a, sizeof(double) * (size_t)(n)), out += sizeof(double) * (size_t)(n)
    RB_PUT(inst->x, RB_MODEL.n_x);
    RB_PUT(inst->u, RB_MODEL.n_u);
    RB_PUT(inst->y, RB_MODEL.n_y);
    RB_PUT(inst->p, RB_MODEL.n_p);
    RB_PUT(inst->c, RB_MODEL.n_c);
#undef RB_PUT
}

/* NULL if the buffer is this FMU's state in this format, else what is wrong with it. */
static const char *rb_state_problem(const unsigned char *in, size_t size) {
    unsigned expected[RB_HEADER_WORDS], header[RB_HEADER_WORDS];
    const unsigned char *values = in + sizeof header;
    double d;
    size_t i, n;
    if (!in || size != rb_state_size()) return "its size differs from this FMU's state size";
    memcpy(header, in, sizeof header);
    rb_header(NULL, expected);
    if (header[0] != expected[0]) return "it is not a raybot_fmu FMU state (wrong magic number)";
    if (header[1] != expected[1]) return "its format version differs from this FMU's";
    if (header[2] != expected[2] || header[3] != expected[3]) return "it belongs to another FMU (GUID differs)";
    for (i = 4; i <= 8; i++)
        if (header[i] != expected[i]) return "its sizes differ from this FMU's";
    if (header[9] > (unsigned)RB_TERMINATED || header[11] != 0u) return "its phase is not one the FMU can be in";
    if (header[10] != (unsigned)fmi2OK && header[10] != (unsigned)fmi2Warning && header[10] != (unsigned)fmi2Discard)
        return "its last step status is not one the FMU reports";
    n = (size - sizeof header) / sizeof(double);
    for (i = 0; i < n; i++) {
        memcpy(&d, values + i * sizeof(double), sizeof d);
        if (i == 1 ? !(d > 0.0) : !isfinite(d)) return "it holds a non-finite value";
    }
    return NULL;
}

static void rb_read_state(rb_instance *inst, const unsigned char *in) {
    unsigned header[RB_HEADER_WORDS];
    double pair[2];
    memcpy(header, in, sizeof header);
    in += sizeof header;
    memcpy(pair, in, sizeof pair);
    in += sizeof pair;
    inst->phase = (rb_phase)header[9];
    inst->last_step = (fmi2Status)header[10];
    inst->time = pair[0];
    inst->h_max = pair[1];
#define RB_GET(a, n) memcpy(a, in, sizeof(double) * (size_t)(n)), in += sizeof(double) * (size_t)(n)
    RB_GET(inst->x, RB_MODEL.n_x);
    RB_GET(inst->u, RB_MODEL.n_u);
    RB_GET(inst->y, RB_MODEL.n_y);
    RB_GET(inst->p, RB_MODEL.n_p);
    RB_GET(inst->c, RB_MODEL.n_c);
#undef RB_GET
}

static rb_state *rb_new_state(rb_instance *inst, const char *call) {
    rb_state *state = inst->callbacks.allocateMemory(1, sizeof(rb_state) + rb_state_size());
    if (!state) rb_log(inst, fmi2Error, call, "out of memory for an FMU state of %u bytes", (unsigned)rb_state_size());
    else state->size = rb_state_size();
    return state;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    rb_instance *inst = c;
    const char *call = "fmi2GetFMUstate";
    rb_state *state;
    if (!inst || rb_check_phase(inst, call, RB_ANY) != fmi2OK) return fmi2Error;
    if (!FMUstate) {
        rb_log(inst, fmi2Error, call, "no place for the state (NULL pointer)");
        return fmi2Error;
    }
    state = *FMUstate;
    if (state && state->size != rb_state_size()) {
        rb_log(inst, fmi2Error, call, "the state given to overwrite is not one of this FMU's");
        return fmi2Error;
    }
    if (!state && !(state = rb_new_state(inst, call))) return fmi2Error;
    rb_write_state(inst, state->bytes);
    *FMUstate = state;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    rb_instance *inst = c;
    const char *call = "fmi2SetFMUstate";
    rb_state *state = FMUstate;
    const char *problem;
    if (!inst || rb_check_phase(inst, call, RB_ANY) != fmi2OK) return fmi2Error;
    problem = state ? rb_state_problem(state->bytes, state->size) : "it is NULL";
    if (problem) {
        rb_log(inst, fmi2Error, call, "state refused: %s", problem);
        return fmi2Error;
    }
    rb_read_state(inst, state->bytes);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    rb_instance *inst = c;
    if (!inst || rb_check_phase(inst, "fmi2FreeFMUstate", RB_ANY) != fmi2OK) return fmi2Error;
    if (FMUstate && *FMUstate) {
        inst->callbacks.freeMemory(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    rb_instance *inst = c;
    rb_state *state = FMUstate;
    if (!inst || rb_check_phase(inst, "fmi2SerializedFMUstateSize", RB_ANY) != fmi2OK) return fmi2Error;
    if (!state || !size) {
        rb_log(inst, fmi2Error, "fmi2SerializedFMUstateSize", "NULL state or size pointer");
        return fmi2Error;
    }
    *size = state->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    rb_instance *inst = c;
    const char *call = "fmi2SerializeFMUstate";
    rb_state *state = FMUstate;
    const char *problem;
    if (!inst || rb_check_phase(inst, call, RB_ANY) != fmi2OK) return fmi2Error;
    problem = !state ? "the state is NULL" : !serializedState ? "the buffer is NULL"
              : size < state->size ? "the buffer is smaller than fmi2SerializedFMUstateSize" : NULL;
    if (problem) {
        rb_log(inst, fmi2Error, call, "%s", problem);
        return fmi2Error;
    }
    memcpy(serializedState, state->bytes, state->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    rb_instance *inst = c;
    const char *call = "fmi2DeSerializeFMUstate";
    const char *problem;
    rb_state *state;
    if (!inst || rb_check_phase(inst, call, RB_ANY) != fmi2OK) return fmi2Error;
    if (!FMUstate) {
        rb_log(inst, fmi2Error, call, "no place for the state (NULL pointer)");
        return fmi2Error;
    }
    problem = rb_state_problem((const unsigned char *)serializedState, size);
    if (problem) {
        rb_log(inst, fmi2Error, call, "serialized state of %u bytes refused: %s", (unsigned)size, problem);
        return fmi2Error;
    }
    state = *FMUstate; /* a state this FMU returned before is reused (all of its states have one size) */
    if (!state && !(state = rb_new_state(inst, call))) return fmi2Error;
    memcpy(state->bytes, serializedState, size);
    *FMUstate = state;
    return fmi2OK;
}
