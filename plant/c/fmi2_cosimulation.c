/*
 * fmi2_cosimulation.c: a model-independent FMI 2.0 Co-Simulation wrapper around three
 * CasADi-generated functions (see model_interface.h):
 *
 *   init(p) -> x0,   step(x, u, p, dt) -> (x_next, act),   actuators(x, u, p) -> act.
 *
 * Every model-specific fact (sizes, value references, start values, parameter ranges,
 * function names) comes from the generated "model_config.h". Written once, in the spirit
 * of the Modelica Reference-FMUs; C99, no global mutable state but the registry of live
 * instances (which refuses calls on a freed instance): each instance owns its
 * state, its CasADi work area and its CasADi memory slots, so any number of instances can
 * live in one process.
 *
 * Semantics:
 *   - Value references: outputs MODEL_VR_OUTPUTS.., inputs MODEL_VR_INPUTS..,
 *     parameters MODEL_VR_PARAMETERS.. (consecutive, in table order).
 *   - Parameters (variability "fixed") can be set until fmi2ExitInitializationMode; a value
 *     that is non-finite or outside its range is rejected with fmi2Error and a log message,
 *     and the old value is kept. Inputs can be set at any time (finite values only).
 *   - Before fmi2ExitInitializationMode the outputs are computed on demand from the current
 *     parameters and inputs (x = init(p), act = actuators(x, u, p)).
 *     fmi2ExitInitializationMode computes them once more; from then on x and act change only
 *     in fmi2DoStep (act = the actuator values applied during the last internal step).
 *   - fmi2ExitInitializationMode refuses parameters that break one of the model's ordered
 *     pairs (MODEL_ORDERED_PAIRS: p[lower] <= p[upper], e.g. f_min <= f_max) with fmi2Error.
 *   - fmi2DoStep(t, h) takes floor(h / MODEL_INNER_STEP + 1e-9) steps of MODEL_INNER_STEP,
 *     then one shorter step with the remainder if it exceeds 1e-12 s. A non-finite state or
 *     actuator value ends the step with fmi2Error (the last finite state is kept). Refused
 *     with fmi2Error before anything is integrated: a non-finite t or h, h <= 0 (FMI 2.0
 *     requires h > 0), h longer than MAX_INNER_STEPS inner steps, t not the instance's time
 *     (relative tolerance 1e-9), and t + h == t (h below the resolution of the time).
 *   - Errors and warnings are always reported through the logger callback; the trace of
 *     calls (category "logCalls") only when logging is on.
 *   - fmi2Get/SetFMUstate and (de)serialization copy x, u, p, act and time. A serialized
 *     state is the GUID (GUID_BYTES, NUL-padded), a header (SERIAL_VERSION and the size of
 *     model_state_t, two uint32 in the byte order of the platform) and the model_state_t
 *     bytes; fmi2DeSerializeFMUstate and fmi2SetFMUstate check every field (a valid mode and
 *     flag, a finite time and finite x, u, act, parameters in range, ordered pairs kept once
 *     initialized) before using it.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_config.h"

/* ---- compile-time checks of the generated configuration ------------------------------ */

#if !defined(MODEL_N_X) || !defined(MODEL_N_U) || !defined(MODEL_N_P) || \
    !defined(MODEL_N_ACT) || !defined(MODEL_N_OUTPUTS)
#error "model_config.h must define MODEL_N_X, MODEL_N_U, MODEL_N_P, MODEL_N_ACT, MODEL_N_OUTPUTS"
#endif
#if !defined(MODEL_FN_INIT) || !defined(MODEL_FN_STEP) || !defined(MODEL_FN_ACTUATORS)
#error "model_config.h must define MODEL_FN_INIT, MODEL_FN_STEP, MODEL_FN_ACTUATORS"
#endif
#if !defined(MODEL_GUID) || !defined(MODEL_INNER_STEP) || !defined(MODEL_IDENTIFIER_STRING)
#error "model_config.h must define MODEL_GUID, MODEL_INNER_STEP, MODEL_IDENTIFIER_STRING"
#endif
#if !defined(MODEL_N_ORDERED_PAIRS)
#error "model_config.h must define MODEL_N_ORDERED_PAIRS and MODEL_ORDERED_PAIRS (0 and a dummy entry if none)"
#endif

#define LEN_X MODEL_ARRAY_LEN(MODEL_N_X)
#define LEN_U MODEL_ARRAY_LEN(MODEL_N_U)
#define LEN_P MODEL_ARRAY_LEN(MODEL_N_P)
#define LEN_ACT MODEL_ARRAY_LEN(MODEL_N_ACT)

/* A remainder of a communication step shorter than this (s) is not stepped. */
#define MIN_REMAINDER 1e-12

/* Most inner steps one fmi2DoStep takes: 1e6, i.e. 1000 s at a 1 kHz inner rate, far longer
 * than any communication step. It bounds the time one call can take (0.5 s measured for the
 * tilt-rotor, whose inner step costs about 0.5 us), so a step size in ms given as s, or a
 * garbage one such as 1e19 s, is refused at once instead of overflowing the step count (a
 * long) or running for hours. */
#define MAX_INNER_STEPS 1000000L

/* ---- the CasADi functions, as a table -------------------------------------------------- */

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define STR_(a) #a
#define STR(a) STR_(a)

typedef struct {
    const char *name;
    int (*eval)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
    int (*work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
    int (*checkout)(void);
    void (*release)(int mem);
    void (*incref)(void);
    void (*decref)(void);
} casadi_fn_t;

#define CASADI_FN_ENTRY(f) \
    { STR(f), f, CAT(f, _work), CAT(f, _checkout), CAT(f, _release), CAT(f, _incref), CAT(f, _decref) }

enum { FN_INIT = 0, FN_STEP = 1, FN_ACTUATORS = 2, N_FN = 3 };

static const casadi_fn_t CASADI_FNS[N_FN] = {
    CASADI_FN_ENTRY(MODEL_FN_INIT),
    CASADI_FN_ENTRY(MODEL_FN_STEP),
    CASADI_FN_ENTRY(MODEL_FN_ACTUATORS),
};

/* ---- instance data --------------------------------------------------------------------- */

typedef enum {
    MODE_INSTANTIATED = 0,
    MODE_INITIALIZATION,
    MODE_STEP_COMPLETE,
    MODE_TERMINATED,
    MODE_ERROR
} instance_mode_t;

static const char *const MODE_NAMES[] = {
    "instantiated", "initialization mode", "step complete", "terminated", "error"
};

/* The part of an instance that fmi2GetFMUstate copies. */
typedef struct {
    double time;               /* s */
    int mode;                  /* an instance_mode_t; an int, so a bad serialized value is
                                  only ever compared, never used as an index */
    int outputs_stale;         /* 1: x and act must be recomputed from p and u (before init) */
    double x[LEN_X];
    double u[LEN_U];
    double p[LEN_P];
    double act[LEN_ACT];
} model_state_t;

typedef struct {
    model_state_t s;
    double x_next[LEN_X];      /* step outputs, committed only when finite */
    double act_next[LEN_ACT];

    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int log_calls;             /* category "logCalls" enabled */

    /* CasADi work area, sized for the largest of the three functions */
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    int mem[N_FN];
    int mem_valid[N_FN];

    void *next_live;           /* the registry of live instances (live_instances) */
} instance_t;

/* ---- the registry of live instances -------------------------------------------------------- */

/* Every instance from fmi2Instantiate until fmi2FreeInstance, in a list guarded by a spin lock:
 * the one piece of global state, so that a call with a pointer that is not (or no longer) a live
 * instance of this binary -- fmi2FreeInstance twice, fmi2DoStep after fmi2FreeInstance -- is
 * refused with fmi2Error (fmi2FreeInstance: ignored) instead of touching freed memory. FMI 2.0
 * leaves such calls undefined; they crashed the process. Nothing can be logged for them: the
 * logger was the freed instance's. The lock uses the GCC/Clang __atomic builtins. */
static instance_t *live_instances = NULL;
#if defined(__GNUC__) || defined(__clang__)
static char live_lock = 0;
static void lock_live(void) { while (__atomic_test_and_set(&live_lock, __ATOMIC_ACQUIRE)) { } }
static void unlock_live(void) { __atomic_clear(&live_lock, __ATOMIC_RELEASE); }
#else
static void lock_live(void) { }
static void unlock_live(void) { }
#endif

static void register_instance(instance_t *inst)
{
    lock_live();
    inst->next_live = live_instances;
    live_instances = inst;
    unlock_live();
}

/* 1 if c is a live instance (and, with remove, take it out of the registry). */
static int live_instance(const void *c, int remove)
{
    instance_t **link;
    int found = 0;
    if (c == NULL) return 0;
    lock_live();
    for (link = &live_instances; *link != NULL; link = (instance_t **)&(*link)->next_live) {
        if (*link == c) {
            found = 1;
            if (remove) *link = (instance_t *)(*link)->next_live;
            break;
        }
    }
    unlock_live();
    return found;
}

/* ---- logging ----------------------------------------------------------------------------- */

/* Format a message and pass it to the logger. The logger's message argument is itself a
 * format string, so '%' is escaped as "%%". Errors and warnings are always reported, OK-level
 * messages (category "logCalls") only when enabled. */
static void log_message(const instance_t *inst, fmi2Status status, const char *category,
                        const char *fmt, ...)
{
    char text[1024];
    char escaped[2 * sizeof text];
    va_list ap;
    size_t i, j = 0;

    if (inst == NULL || inst->logger == NULL) return;
    if (status == fmi2OK && !inst->log_calls) return;

    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);

    for (i = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    inst->logger(inst->env, inst->instance_name, status, category, escaped);
}

#define LOG_ERROR(inst, ...) log_message((inst), fmi2Error, "logStatusError", __VA_ARGS__)
#define LOG_WARNING(inst, ...) log_message((inst), fmi2Warning, "logStatusWarning", __VA_ARGS__)
#define LOG_CALL(inst, ...) log_message((inst), fmi2OK, "logCalls", __VA_ARGS__)

/* Check that the instance is live (the registry) and that fn may be called in its current mode
 * (allowed: bit mask of 1 << instance_mode_t). */
static int allowed(const instance_t *inst, const char *fn, unsigned allowed_modes)
{
    if (!live_instance(inst, 0)) return 0; /* NULL, freed or not an instance: nothing to log to */
    if (!(allowed_modes & (1u << inst->s.mode))) {
        LOG_ERROR(inst, "%s must not be called in state '%s'", fn, MODE_NAMES[inst->s.mode]);
        return 0;
    }
    return 1;
}

#define M_INST (1u << MODE_INSTANTIATED)
#define M_INIT (1u << MODE_INITIALIZATION)
#define M_STEP (1u << MODE_STEP_COMPLETE)
#define M_TERM (1u << MODE_TERMINATED)
#define M_ERR (1u << MODE_ERROR)
#define M_ANY (M_INST | M_INIT | M_STEP | M_TERM | M_ERR)

/* ---- model evaluation -------------------------------------------------------------------- */

static int all_finite(const double *v, int n, int *bad)
{
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            *bad = i;
            return 0;
        }
    }
    return 1;
}

/* Evaluate CasADi function k with the given arguments and results; 0 on success. */
static int call_fn(instance_t *inst, int k, const double **args, int n_args, double **results,
                   int n_results)
{
    int i, flag;
    for (i = 0; i < n_args; i++) inst->arg[i] = args[i];
    for (i = 0; i < n_results; i++) inst->res[i] = results[i];
    flag = CASADI_FNS[k].eval(inst->arg, inst->res, inst->iw, inst->w, inst->mem[k]);
    if (flag != 0) {
        LOG_ERROR(inst, "CasADi function %s failed (return code %d)", CASADI_FNS[k].name, flag);
        return -1;
    }
    return 0;
}

/* act = actuators(x, u, p) into `act`; 0 on success. */
static int eval_actuators(instance_t *inst, const double *x, double *act)
{
    const double *args[3];
    double *results[1];
    args[0] = x;
    args[1] = inst->s.u;
    args[2] = inst->s.p;
    results[0] = act;
    return call_fn(inst, FN_ACTUATORS, args, 3, results, 1);
}

/* x = init(p), act = actuators(x, u, p), both checked to be finite; 0 on success. */
static int compute_initial_outputs(instance_t *inst)
{
    const double *args[1];
    double *results[1];
    int bad;

    args[0] = inst->s.p;
    results[0] = inst->x_next;
    if (call_fn(inst, FN_INIT, args, 1, results, 1) != 0) return -1;
    if (!all_finite(inst->x_next, MODEL_N_X, &bad)) {
        LOG_ERROR(inst, "initial state x[%d] = %g is not finite (check the parameters)", bad,
                  inst->x_next[bad]);
        return -1;
    }
    if (eval_actuators(inst, inst->x_next, inst->act_next) != 0) return -1;
    if (!all_finite(inst->act_next, MODEL_N_ACT, &bad)) {
        LOG_ERROR(inst, "initial actuator value act[%d] = %g is not finite", bad, inst->act_next[bad]);
        return -1;
    }
    memcpy(inst->s.x, inst->x_next, sizeof inst->s.x);
    memcpy(inst->s.act, inst->act_next, sizeof inst->s.act);
    inst->s.outputs_stale = 0;
    return 0;
}

/* One internal step of length dt (s) from the current state; commits x and act only if
 * they are finite. 0 on success. */
static int inner_step(instance_t *inst, double dt)
{
    const double *args[4];
    double *results[2];
    int bad;

    args[0] = inst->s.x;
    args[1] = inst->s.u;
    args[2] = inst->s.p;
    args[3] = &dt;
    results[0] = inst->x_next;
    results[1] = inst->act_next;
    if (call_fn(inst, FN_STEP, args, 4, results, 2) != 0) return -1;
    if (!all_finite(inst->x_next, MODEL_N_X, &bad)) {
        LOG_ERROR(inst, "state x[%d] became non-finite (%g) in the step from t = %.17g s (dt = %g s)",
                  bad, inst->x_next[bad], inst->s.time, dt);
        return -1;
    }
    if (!all_finite(inst->act_next, MODEL_N_ACT, &bad)) {
        LOG_ERROR(inst, "actuator value act[%d] became non-finite (%g) in the step from t = %.17g s",
                  bad, inst->act_next[bad], inst->s.time);
        return -1;
    }
    memcpy(inst->s.x, inst->x_next, sizeof inst->s.x);
    memcpy(inst->s.act, inst->act_next, sizeof inst->s.act);
    return 0;
}

/* Start values of inputs and parameters, time 0, mode "instantiated". */
static void set_start_values(instance_t *inst)
{
    int i;
    memset(&inst->s, 0, sizeof inst->s);
    for (i = 0; i < MODEL_N_U; i++) inst->s.u[i] = MODEL_INPUTS[i].start;
    for (i = 0; i < MODEL_N_P; i++) inst->s.p[i] = MODEL_PARAMETERS[i].start;
    inst->s.time = 0.0;
    inst->s.mode = MODE_INSTANTIATED;
    inst->s.outputs_stale = 1;
}

/* Describe the allowed range of v into buf, e.g. "> 0", "in [0, 10]". */
static void range_text(const model_variable_t *v, char *buf, size_t size)
{
    if (v->has_min && v->has_max) {
        snprintf(buf, size, "in %s%.15g, %.15g]", v->min_exclusive ? "(" : "[", v->min, v->max);
    } else if (v->has_min) {
        snprintf(buf, size, "%s %.15g", v->min_exclusive ? ">" : ">=", v->min);
    } else if (v->has_max) {
        snprintf(buf, size, "<= %.15g", v->max);
    } else {
        snprintf(buf, size, "finite");
    }
}

static int in_range(const model_variable_t *v, double value)
{
    if (!isfinite(value)) return 0;
    if (v->has_min && (v->min_exclusive ? !(value > v->min) : !(value >= v->min))) return 0;
    if (v->has_max && !(value <= v->max)) return 0;
    return 1;
}

/* 0 if the parameters p keep every ordered pair p[lower] <= p[upper] of the model; otherwise
 * logs the first broken pair (prefixed with fn) and returns -1. */
static int check_ordered_pairs(const instance_t *inst, const double *p, const char *fn)
{
    int k;
    for (k = 0; k < MODEL_N_ORDERED_PAIRS; k++) {
        const model_variable_t *lo = &MODEL_PARAMETERS[MODEL_ORDERED_PAIRS[k].lower];
        const model_variable_t *hi = &MODEL_PARAMETERS[MODEL_ORDERED_PAIRS[k].upper];
        const double a = p[MODEL_ORDERED_PAIRS[k].lower], b = p[MODEL_ORDERED_PAIRS[k].upper];
        if (!(a <= b)) {
            LOG_ERROR(inst, "%s: parameter %s = %.15g must be <= %s = %.15g%s%s%s (the model "
                            "declares %s <= %s)", fn, lo->name, a, hi->name, b,
                      lo->unit[0] ? " (" : "", lo->unit, lo->unit[0] ? ")" : "", lo->name, hi->name);
            return -1;
        }
    }
    return 0;
}

/* 0 if s is a state this instance can take: a known mode, outputs_stale 0 or 1, a finite
 * time, finite x, u and act, parameters in range and, in "step complete" (the only mode that
 * steps), the ordered pairs kept. Otherwise logs what is wrong (prefixed with fn) and returns
 * -1. Nothing in s is used as an index before it is checked. */
static int check_state(const instance_t *inst, const model_state_t *s, const char *fn)
{
    char range[128];
    int i, bad;

    if (s->mode < MODE_INSTANTIATED || s->mode > MODE_ERROR) {
        LOG_ERROR(inst, "%s: mode = %d is not an instance state (%d..%d)", fn, s->mode,
                  (int)MODE_INSTANTIATED, (int)MODE_ERROR);
        return -1;
    }
    if (s->outputs_stale != 0 && s->outputs_stale != 1) {
        LOG_ERROR(inst, "%s: outputs_stale = %d must be 0 or 1", fn, s->outputs_stale);
        return -1;
    }
    if (!isfinite(s->time)) {
        LOG_ERROR(inst, "%s: time = %g s is not finite", fn, s->time);
        return -1;
    }
    if (!all_finite(s->x, MODEL_N_X, &bad)) {
        LOG_ERROR(inst, "%s: state x[%d] = %g is not finite", fn, bad, s->x[bad]);
        return -1;
    }
    if (!all_finite(s->u, MODEL_N_U, &bad)) {
        LOG_ERROR(inst, "%s: input %s = %g is not finite", fn, MODEL_INPUTS[bad].name, s->u[bad]);
        return -1;
    }
    if (!all_finite(s->act, MODEL_N_ACT, &bad)) {
        LOG_ERROR(inst, "%s: actuator value act[%d] = %g is not finite", fn, bad, s->act[bad]);
        return -1;
    }
    for (i = 0; i < MODEL_N_P; i++) {
        const model_variable_t *var = &MODEL_PARAMETERS[i];
        if (!in_range(var, s->p[i])) {
            range_text(var, range, sizeof range);
            LOG_ERROR(inst, "%s: parameter %s = %.15g is out of range: must be %s", fn, var->name,
                      s->p[i], range);
            return -1;
        }
    }
    if (s->mode == MODE_STEP_COMPLETE && check_ordered_pairs(inst, s->p, fn) != 0) {
        return -1;
    }
    return 0;
}

/* What a value reference refers to; *index is the position inside its group. */
typedef enum { VR_UNKNOWN = 0, VR_OUTPUT, VR_INPUT, VR_PARAMETER } vr_kind_t;

static vr_kind_t classify_vr(fmi2ValueReference vr, int *index)
{
    const long r = (long)vr;
    if (r - MODEL_VR_OUTPUTS >= 0 && r - MODEL_VR_OUTPUTS < MODEL_N_OUTPUTS) {
        *index = (int)(r - MODEL_VR_OUTPUTS);
        return VR_OUTPUT;
    }
    if (r - MODEL_VR_INPUTS >= 0 && r - MODEL_VR_INPUTS < MODEL_N_U) {
        *index = (int)(r - MODEL_VR_INPUTS);
        return VR_INPUT;
    }
    if (r - MODEL_VR_PARAMETERS >= 0 && r - MODEL_VR_PARAMETERS < MODEL_N_P) {
        *index = (int)(r - MODEL_VR_PARAMETERS);
        return VR_PARAMETER;
    }
    *index = -1;
    return VR_UNKNOWN;
}

/* ---- common functions -------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    instance_t *inst = (instance_t *)c;
    size_t i;
    fmi2Status status = fmi2OK;

    if (!allowed(inst, "fmi2SetDebugLogging", M_ANY)) return fmi2Error;
    if (nCategories == 0) {
        inst->log_calls = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    for (i = 0; i < nCategories; i++) {
        const char *cat = categories[i];
        if (cat == NULL) {
            LOG_ERROR(inst, "fmi2SetDebugLogging: category %u is NULL", (unsigned)i);
            status = fmi2Error;
        } else if (strcmp(cat, "logCalls") == 0) {
            inst->log_calls = loggingOn ? 1 : 0;
        } else if (strcmp(cat, "logStatusError") == 0 || strcmp(cat, "logStatusWarning") == 0) {
            /* errors and warnings are always reported */
        } else {
            LOG_ERROR(inst, "fmi2SetDebugLogging: unknown log category '%s' (known: logStatusError, "
                            "logStatusWarning, logCalls)", cat);
            status = fmi2Error;
        }
    }
    return status;
}

static void free_instance(instance_t *inst)
{
    int k;
    if (inst == NULL) return;
    for (k = 0; k < N_FN; k++) {
        if (inst->mem_valid[k]) {
            CASADI_FNS[k].release(inst->mem[k]);
            CASADI_FNS[k].decref();
        }
    }
    free((void *)inst->arg);
    free(inst->res);
    free(inst->iw);
    free(inst->w);
    free(inst->instance_name);
    free(inst);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    instance_t *inst;
    casadi_int max_arg = 4, max_res = 2, max_iw = 1, max_w = 1;
    size_t name_len;
    int k;

    (void)fmuResourceLocation;
    (void)visible;

    inst = (instance_t *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    if (functions != NULL) {
        inst->logger = functions->logger;
        inst->env = functions->componentEnvironment;
    }
    inst->log_calls = loggingOn ? 1 : 0;

    if (instanceName == NULL) instanceName = "";
    name_len = strlen(instanceName);
    inst->instance_name = (char *)malloc(name_len + 1);
    if (inst->instance_name == NULL) {
        free_instance(inst);
        return NULL;
    }
    memcpy(inst->instance_name, instanceName, name_len + 1);

    if (fmuType != fmi2CoSimulation) {
        LOG_ERROR(inst, "%s supports Co-Simulation only (fmuType = %d)", MODEL_IDENTIFIER_STRING,
                  (int)fmuType);
        free_instance(inst);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        LOG_ERROR(inst, "wrong GUID %s, expected %s", fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        free_instance(inst);
        return NULL;
    }

    /* work area: the largest requirement of the three functions */
    for (k = 0; k < N_FN; k++) {
        casadi_int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0;
        if (CASADI_FNS[k].work(&sz_arg, &sz_res, &sz_iw, &sz_w) != 0) {
            LOG_ERROR(inst, "CasADi function %s: work size query failed", CASADI_FNS[k].name);
            free_instance(inst);
            return NULL;
        }
        if (sz_arg > max_arg) max_arg = sz_arg;
        if (sz_res > max_res) max_res = sz_res;
        if (sz_iw > max_iw) max_iw = sz_iw;
        if (sz_w > max_w) max_w = sz_w;
    }
    inst->arg = (const casadi_real **)calloc((size_t)max_arg, sizeof *inst->arg);
    inst->res = (casadi_real **)calloc((size_t)max_res, sizeof *inst->res);
    inst->iw = (casadi_int *)calloc((size_t)max_iw, sizeof *inst->iw);
    inst->w = (casadi_real *)calloc((size_t)max_w, sizeof *inst->w);
    if (!inst->arg || !inst->res || !inst->iw || !inst->w) {
        LOG_ERROR(inst, "out of memory allocating the CasADi work area");
        free_instance(inst);
        return NULL;
    }
    for (k = 0; k < N_FN; k++) {
        CASADI_FNS[k].incref();
        inst->mem[k] = CASADI_FNS[k].checkout();
        inst->mem_valid[k] = 1;
        if (inst->mem[k] < 0) {
            LOG_ERROR(inst, "CasADi function %s: no memory slot available", CASADI_FNS[k].name);
            CASADI_FNS[k].decref();
            inst->mem_valid[k] = 0;
            free_instance(inst);
            return NULL;
        }
    }

    set_start_values(inst);
    register_instance(inst);
    LOG_CALL(inst, "fmi2Instantiate: %s, %d states, %d inputs, %d parameters, %d outputs, inner step %g s",
             MODEL_IDENTIFIER_STRING, MODEL_N_X, MODEL_N_U, MODEL_N_P, MODEL_N_OUTPUTS,
             MODEL_INNER_STEP);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    instance_t *inst = (instance_t *)c;
    if (!live_instance(inst, 1)) return; /* NULL, already freed or not an instance: ignored */
    LOG_CALL(inst, "fmi2FreeInstance");
    free_instance(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    instance_t *inst = (instance_t *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!allowed(inst, "fmi2SetupExperiment", M_INST)) return fmi2Error;
    if (!isfinite(startTime)) {
        LOG_ERROR(inst, "fmi2SetupExperiment: startTime is not finite");
        return fmi2Error;
    }
    inst->s.time = startTime;
    LOG_CALL(inst, "fmi2SetupExperiment: startTime = %.17g s", startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2EnterInitializationMode", M_INST)) return fmi2Error;
    inst->s.mode = MODE_INITIALIZATION;
    LOG_CALL(inst, "fmi2EnterInitializationMode");
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2ExitInitializationMode", M_INIT)) return fmi2Error;
    if (check_ordered_pairs(inst, inst->s.p, "fmi2ExitInitializationMode") != 0 ||
        compute_initial_outputs(inst) != 0) {
        inst->s.mode = MODE_ERROR;
        return fmi2Error;
    }
    inst->s.mode = MODE_STEP_COMPLETE;
    LOG_CALL(inst, "fmi2ExitInitializationMode: x = init(p) computed at t = %.17g s", inst->s.time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2Terminate", M_INIT | M_STEP | M_ERR)) return fmi2Error;
    inst->s.mode = MODE_TERMINATED;
    LOG_CALL(inst, "fmi2Terminate at t = %.17g s", inst->s.time);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2Reset", M_ANY)) return fmi2Error;
    set_start_values(inst);
    LOG_CALL(inst, "fmi2Reset");
    return fmi2OK;
}

/* ---- getting and setting values ------------------------------------------------------------ */

/* Bring x and act up to date before initialization (they follow p and u until then). */
static int refresh_outputs(instance_t *inst)
{
    if (inst->s.outputs_stale &&
        (inst->s.mode == MODE_INSTANTIATED || inst->s.mode == MODE_INITIALIZATION)) {
        return compute_initial_outputs(inst);
    }
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    instance_t *inst = (instance_t *)c;
    fmi2Status status = fmi2OK;
    size_t i;

    if (!allowed(inst, "fmi2GetReal", M_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || value == NULL) {
        LOG_ERROR(inst, "fmi2GetReal: NULL argument");
        return fmi2Error;
    }
    if (refresh_outputs(inst) != 0) status = fmi2Error;
    for (i = 0; i < nvr; i++) {
        int j;
        switch (classify_vr(vr[i], &j)) {
        case VR_OUTPUT: {
            const model_output_t *o = &MODEL_OUTPUTS[j];
            value[i] = o->source == MODEL_SOURCE_STATE ? inst->s.x[o->index] : inst->s.act[o->index];
            break;
        }
        case VR_INPUT:
            value[i] = inst->s.u[j];
            break;
        case VR_PARAMETER:
            value[i] = inst->s.p[j];
            break;
        default:
            LOG_ERROR(inst, "fmi2GetReal: unknown value reference %u", (unsigned)vr[i]);
            status = fmi2Error;
        }
    }
    return status;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    instance_t *inst = (instance_t *)c;
    fmi2Status status = fmi2OK;
    char range[128];
    size_t i;

    if (!allowed(inst, "fmi2SetReal", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || value == NULL) {
        LOG_ERROR(inst, "fmi2SetReal: NULL argument");
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        const double v = value[i];
        const model_variable_t *var;
        int j;
        switch (classify_vr(vr[i], &j)) {
        case VR_INPUT:
            var = &MODEL_INPUTS[j];
            if (!isfinite(v)) {
                LOG_ERROR(inst, "input %s = %g is not finite; keeping %.17g", var->name, v, inst->s.u[j]);
                status = fmi2Error;
                break;
            }
            inst->s.u[j] = v;
            inst->s.outputs_stale = 1;
            break;
        case VR_PARAMETER:
            var = &MODEL_PARAMETERS[j];
            if (inst->s.mode != MODE_INSTANTIATED && inst->s.mode != MODE_INITIALIZATION) {
                LOG_ERROR(inst, "parameter %s cannot be set after initialization (variability "
                                "\"fixed\"); call fmi2Reset first", var->name);
                status = fmi2Error;
                break;
            }
            if (!in_range(var, v)) {
                range_text(var, range, sizeof range);
                LOG_ERROR(inst, "parameter %s = %.15g is out of range: must be %s%s%s%s", var->name, v,
                          range, var->unit[0] ? " (" : "", var->unit, var->unit[0] ? ")" : "");
                status = fmi2Error;
                break;
            }
            inst->s.p[j] = v;
            inst->s.outputs_stale = 1;
            break;
        case VR_OUTPUT:
            LOG_ERROR(inst, "output %s cannot be set", MODEL_OUTPUTS[j].name);
            status = fmi2Error;
            break;
        default:
            LOG_ERROR(inst, "fmi2SetReal: unknown value reference %u", (unsigned)vr[i]);
            status = fmi2Error;
        }
    }
    return status;
}

/* The model has Real variables only: any Integer/Boolean/String value reference is unknown. */
static fmi2Status no_such_variables(instance_t *inst, const char *fn, const fmi2ValueReference vr[],
                                    size_t nvr)
{
    if (!allowed(inst, fn, M_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(inst, "%s: unknown value reference %u (the model has Real variables only)", fn,
              vr != NULL ? (unsigned)vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    (void)value;
    return no_such_variables((instance_t *)c, "fmi2GetInteger", vr, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    (void)value;
    return no_such_variables((instance_t *)c, "fmi2GetBoolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)value;
    return no_such_variables((instance_t *)c, "fmi2GetString", vr, nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    (void)value;
    return no_such_variables((instance_t *)c, "fmi2SetInteger", vr, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    (void)value;
    return no_such_variables((instance_t *)c, "fmi2SetBoolean", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)value;
    return no_such_variables((instance_t *)c, "fmi2SetString", vr, nvr);
}

/* ---- FMU state ------------------------------------------------------------------------------ */

/* Serialized layout: the GUID (fixed length, NUL-padded), a header of two uint32 (the layout
 * version SERIAL_VERSION and sizeof(model_state_t)), then the model_state_t bytes. Only a
 * binary with the same GUID reads it back, so the struct layout is the same; the header and
 * check_state guard against a corrupted or forged buffer. */
#define GUID_BYTES 64
#define HEADER_BYTES 8
#define SERIAL_VERSION 2u /* 1: GUID + state, without the header */
#define SERIALIZED_SIZE (GUID_BYTES + HEADER_BYTES + sizeof(model_state_t))

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    instance_t *inst = (instance_t *)c;
    model_state_t *copy;
    if (!allowed(inst, "fmi2GetFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL) {
        LOG_ERROR(inst, "fmi2GetFMUstate: NULL argument");
        return fmi2Error;
    }
    copy = (model_state_t *)*FMUstate;
    if (copy == NULL) {
        copy = (model_state_t *)malloc(sizeof *copy);
        if (copy == NULL) {
            LOG_ERROR(inst, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    *copy = inst->s;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2SetFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL) {
        LOG_ERROR(inst, "fmi2SetFMUstate: NULL state");
        return fmi2Error;
    }
    if (check_state(inst, (const model_state_t *)FMUstate, "fmi2SetFMUstate") != 0) return fmi2Error;
    inst->s = *(const model_state_t *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2FreeFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL) return fmi2OK;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    instance_t *inst = (instance_t *)c;
    (void)FMUstate;
    if (!allowed(inst, "fmi2SerializedFMUstateSize", M_ANY)) return fmi2Error;
    if (size == NULL) {
        LOG_ERROR(inst, "fmi2SerializedFMUstateSize: NULL argument");
        return fmi2Error;
    }
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    instance_t *inst = (instance_t *)c;
    char guid[GUID_BYTES];
    uint32_t header[2];
    if (!allowed(inst, "fmi2SerializeFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL || serializedState == NULL || size < SERIALIZED_SIZE) {
        LOG_ERROR(inst, "fmi2SerializeFMUstate: NULL state or buffer, or buffer smaller than %u bytes",
                  (unsigned)SERIALIZED_SIZE);
        return fmi2Error;
    }
    memset(guid, 0, sizeof guid);
    strncpy(guid, MODEL_GUID, sizeof guid - 1);
    header[0] = SERIAL_VERSION;
    header[1] = (uint32_t)sizeof(model_state_t);
    memcpy(serializedState, guid, GUID_BYTES);
    memcpy(serializedState + GUID_BYTES, header, HEADER_BYTES);
    memcpy(serializedState + GUID_BYTES + HEADER_BYTES, FMUstate, sizeof(model_state_t));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    instance_t *inst = (instance_t *)c;
    char guid[GUID_BYTES];
    uint32_t header[2];
    model_state_t state, *copy;
    if (!allowed(inst, "fmi2DeSerializeFMUstate", M_ANY)) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL || size != SERIALIZED_SIZE) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: expected %u bytes, got %lu",
                  (unsigned)SERIALIZED_SIZE, (unsigned long)size);
        return fmi2Error;
    }
    memset(guid, 0, sizeof guid);
    strncpy(guid, MODEL_GUID, sizeof guid - 1);
    if (memcmp(serializedState, guid, GUID_BYTES) != 0) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: the state was serialized by a different FMU");
        return fmi2Error;
    }
    memcpy(header, serializedState + GUID_BYTES, HEADER_BYTES);
    if (header[0] != SERIAL_VERSION || header[1] != (uint32_t)sizeof(model_state_t)) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: layout version %lu with a %lu-byte state, "
                        "expected version %lu with %lu bytes", (unsigned long)header[0],
                  (unsigned long)header[1], (unsigned long)SERIAL_VERSION,
                  (unsigned long)sizeof(model_state_t));
        return fmi2Error;
    }
    memcpy(&state, serializedState + GUID_BYTES + HEADER_BYTES, sizeof state);
    if (check_state(inst, &state, "fmi2DeSerializeFMUstate") != 0) return fmi2Error;
    copy = (model_state_t *)*FMUstate;
    if (copy == NULL) {
        copy = (model_state_t *)malloc(sizeof *copy);
        if (copy == NULL) {
            LOG_ERROR(inst, "fmi2DeSerializeFMUstate: out of memory");
            return fmi2Error;
        }
    }
    *copy = state;
    *FMUstate = copy;
    return fmi2OK;
}

/* ---- unsupported functions ------------------------------------------------------------------ */

static fmi2Status not_supported(instance_t *inst, const char *fn, const char *why)
{
    if (!live_instance(inst, 0)) return fmi2Error;
    LOG_ERROR(inst, "%s is not supported (%s)", fn, why);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return not_supported((instance_t *)c, "fmi2GetDirectionalDerivative",
                         "providesDirectionalDerivative=\"false\"");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return not_supported((instance_t *)c, "fmi2SetRealInputDerivatives", "canInterpolateInputs=\"false\"");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return not_supported((instance_t *)c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder=\"0\"");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return not_supported((instance_t *)c, "fmi2CancelStep", "fmi2DoStep never returns fmi2Pending");
}

/* ---- stepping ------------------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    instance_t *inst = (instance_t *)c;
    const double t0 = currentCommunicationPoint;
    const double h = communicationStepSize;
    double remainder;
    long n, k;

    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(inst, "fmi2DoStep", M_STEP)) return fmi2Error;
    if (!isfinite(t0)) {
        LOG_ERROR(inst, "fmi2DoStep: currentCommunicationPoint = %g s is not finite", t0);
        return fmi2Error;
    }
    if (!isfinite(h) || !(h > 0.0)) {
        LOG_ERROR(inst, "fmi2DoStep: communicationStepSize = %g s at t = %.17g s is invalid: it must "
                        "be finite and > 0", h, t0);
        return fmi2Error;
    }
    if (h / MODEL_INNER_STEP > (double)MAX_INNER_STEPS + 1e-6) {
        LOG_ERROR(inst, "fmi2DoStep: communicationStepSize = %g s at t = %.17g s is too long: one call "
                        "takes at most %ld inner steps of %g s (%g s), so that it returns in bounded time",
                  h, t0, MAX_INNER_STEPS, MODEL_INNER_STEP, (double)MAX_INNER_STEPS * MODEL_INNER_STEP);
        return fmi2Error;
    }
    if (fabs(t0 - inst->s.time) > 1e-9 * (1.0 + fabs(inst->s.time))) {
        LOG_ERROR(inst, "fmi2DoStep: currentCommunicationPoint = %.17g s does not match the FMU time "
                        "%.17g s", t0, inst->s.time);
        return fmi2Error;
    }
    if (t0 + h == t0) {
        LOG_ERROR(inst, "fmi2DoStep: communicationStepSize = %g s is below the resolution of the time "
                        "t = %.17g s (t + h == t): the state would move while the time stands still", h, t0);
        return fmi2Error;
    }

    n = (long)floor(h / MODEL_INNER_STEP + 1e-9);
    remainder = h - (double)n * MODEL_INNER_STEP;
    for (k = 0; k < n; k++) {
        if (inner_step(inst, MODEL_INNER_STEP) != 0) {
            inst->s.mode = MODE_ERROR;
            return fmi2Error;
        }
        inst->s.time = t0 + (double)(k + 1) * MODEL_INNER_STEP;
    }
    if (remainder > MIN_REMAINDER) {
        if (inner_step(inst, remainder) != 0) {
            inst->s.mode = MODE_ERROR;
            return fmi2Error;
        }
    }
    inst->s.time = t0 + h;
    LOG_CALL(inst, "fmi2DoStep: t = %.17g s, h = %g s (%ld inner steps%s)", t0, h, n,
             remainder > MIN_REMAINDER ? " + remainder" : "");
    return fmi2OK;
}

/* ---- status --------------------------------------------------------------------------------- */

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return not_supported((instance_t *)c, "fmi2GetStatus", "fmi2DoStep never returns fmi2Pending");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2GetRealStatus", M_ANY)) return fmi2Error;
    if (s != fmi2LastSuccessfulTime || value == NULL) {
        return not_supported(inst, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime is available");
    }
    *value = inst->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return not_supported((instance_t *)c, "fmi2GetIntegerStatus", "no integer status is defined");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    instance_t *inst = (instance_t *)c;
    if (!allowed(inst, "fmi2GetBooleanStatus", M_ANY)) return fmi2Error;
    if (s != fmi2Terminated || value == NULL) {
        return not_supported(inst, "fmi2GetBooleanStatus", "only fmi2Terminated is available");
    }
    *value = fmi2False; /* the model never asks the master to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return not_supported((instance_t *)c, "fmi2GetStringStatus", "no string status is defined");
}
