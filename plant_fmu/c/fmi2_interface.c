/* FMI 2.0 entry points (Model Exchange and Co-Simulation from one source).
 * Every call checks the allowed-state mask; refused calls return fmi2Error with
 * a logged reason and change nothing. Physics lives in v15_model.c. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "v15_model.h"

typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_EVENT = 1 << 2,
    S_CONT = 1 << 3,
    S_STEP = 1 << 4,
    S_TERMINATED = 1 << 5,
    S_ERROR = 1 << 6,
} State;

#define S_ANY_ALIVE (S_INSTANTIATED | S_INIT | S_EVENT | S_CONT | S_STEP | S_TERMINATED)
#define S_RUNNING (S_EVENT | S_CONT | S_STEP)

typedef struct {
    ModelData m;
    State state;
    fmi2Type type;
    char *name;
    fmi2CallbackFunctions cb;
    int logging;
    int event_pending;
    double start_time, stop_time;
} Instance;

static void log_msg(Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    if (!c || !c->cb.logger) return;
    if (status == fmi2OK && !c->logging) return;
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the message is passed as the format: escape '%' so any importer's logger
     * (printf-style or not) shows the text as written */
    char esc[1024];
    size_t j = 0;
    for (size_t i = 0; buf[i] && j + 2 < sizeof esc; i++) {
        if (buf[i] == '%') esc[j++] = '%';
        esc[j++] = buf[i];
    }
    esc[j] = 0;
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, esc);
}

/* allowed-state guard: refuse and log when the call is illegal now */
#define GUARD(fname, mask)                                                              \
    Instance *c = (Instance *)comp;                                                     \
    if (!c) return fmi2Error;                                                           \
    if (!(c->state & (mask))) {                                                         \
        log_msg(c, fmi2Error, "logStatusError", "%s: not allowed in the current state", \
                fname);                                                                 \
        return fmi2Error;                                                               \
    }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n,
                               const fmi2String cats[]) {
    GUARD("fmi2SetDebugLogging", S_ANY_ALIVE | S_ERROR)
    (void)n; (void)cats;
    c->logging = on ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)location; (void)visible;
    if (!cb || !cb->logger) return NULL;
    if (!name || !name[0]) {
        cb->logger(cb->componentEnvironment, "?", fmi2Error, "logStatusError",
                   "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        /* another build's modelDescription.xml: its variables may not be ours */
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                   "fmi2Instantiate: GUID %s is not this FMU's (" MODEL_GUID ")",
                   guid ? guid : "(null)");
        return NULL;
    }
    if (type != fmi2ModelExchange && type != fmi2CoSimulation) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                   "fmi2Instantiate: unknown FMU type");
        return NULL;
    }
    Instance *c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->name = (char *)malloc(strlen(name) + 1);
    if (!c->name) { free(c); return NULL; }
    strcpy(c->name, name);
    c->cb = *cb;
    c->type = type;
    c->logging = logging ? 1 : 0;
    model_defaults(&c->m);
    c->state = S_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolDef, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    GUARD("fmi2SetupExperiment", S_INSTANTIATED)
    (void)tolDef; (void)tol;
    if (!isfinite(start)) {
        log_msg(c, fmi2Error, "logStatusError", "fmi2SetupExperiment: start time is not finite");
        return fmi2Error;
    }
    c->start_time = start;
    c->stop_time = stopDef ? stop : INFINITY;
    c->m.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    GUARD("fmi2EnterInitializationMode", S_INSTANTIATED)
    c->state = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    GUARD("fmi2ExitInitializationMode", S_INIT)
    char why[160];
    if (model_setup(&c->m, why, sizeof why)) {
        log_msg(c, fmi2Error, "logStatusError", "fmi2ExitInitializationMode: %s", why);
        return fmi2Error;
    }
    model_initialize(&c->m);
    c->state = c->type == fmi2ModelExchange ? S_EVENT : S_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    GUARD("fmi2Terminate", S_RUNNING)
    c->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    GUARD("fmi2Reset", S_ANY_ALIVE | S_ERROR)
    model_defaults(&c->m);
    c->m.time = c->start_time = 0.0;
    c->state = S_INSTANTIATED;
    return fmi2OK;
}

/* ---------- get / set ---------- */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    GUARD("fmi2GetReal", S_INIT | S_RUNNING | S_TERMINATED)
    if (n > 0 && (!vr || !value)) return fmi2Error;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= N_REAL) {
            log_msg(c, fmi2Error, "logStatusError", "fmi2GetReal: no Real with value reference %u",
                    (unsigned)vr[i]);
            return fmi2Error;
        }
    if (c->state != S_INIT) model_update_outputs(&c->m);
    for (size_t i = 0; i < n; i++) value[i] = c->m.r[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    GUARD("fmi2GetBoolean", S_INIT | S_RUNNING | S_TERMINATED)
    if (n > 0 && (!vr || !value)) return fmi2Error;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= N_BOOL) {
            log_msg(c, fmi2Error, "logStatusError",
                    "fmi2GetBoolean: no Boolean with value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
    if (c->state != S_INIT) model_update_outputs(&c->m);
    for (size_t i = 0; i < n; i++) value[i] = c->m.b[vr[i]] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    GUARD("fmi2GetInteger", S_INIT | S_RUNNING | S_TERMINATED)
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    log_msg(c, fmi2Error, "logStatusError", "fmi2GetInteger: the model has no Integer variables");
    return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    GUARD("fmi2GetString", S_INIT | S_RUNNING | S_TERMINATED)
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    log_msg(c, fmi2Error, "logStatusError", "fmi2GetString: the model has no String variables");
    return fmi2Error;
}

/* which causalities may be set now */
static int settable(const Instance *c, int causality) {
    if (causality == CAUS_INPUT) return c->state & (S_INSTANTIATED | S_INIT | S_RUNNING);
    if (causality == CAUS_PARAMETER) return c->state & (S_INSTANTIATED | S_INIT);
    return 0;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    GUARD("fmi2SetReal", S_INSTANTIATED | S_INIT | S_RUNNING)
    if (n > 0 && (!vr || !value)) return fmi2Error;
    /* check all first: a refused call changes nothing */
    for (size_t i = 0; i < n; i++) {
        fmi2ValueReference r = vr[i];
        if (r >= N_REAL) {
            log_msg(c, fmi2Error, "logStatusError", "fmi2SetReal: no Real with value reference %u",
                    (unsigned)r);
            return fmi2Error;
        }
        if (!settable(c, REAL_CAUSALITY[r])) {
            log_msg(c, fmi2Error, "logStatusError", "fmi2SetReal: %s cannot be set now",
                    REAL_NAME[r]);
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            log_msg(c, fmi2Error, "logStatusError", "fmi2SetReal: %s = %g is not finite",
                    REAL_NAME[r], value[i]);
            return fmi2Error;
        }
        if (value[i] < REAL_MIN[r] || value[i] > REAL_MAX[r]) {
            log_msg(c, fmi2Error, "logStatusError",
                    "fmi2SetReal: %s = %g is outside [%g, %g]", REAL_NAME[r], value[i],
                    REAL_MIN[r], REAL_MAX[r]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < n; i++) c->m.r[vr[i]] = value[i];
    c->m.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    GUARD("fmi2SetBoolean", S_INSTANTIATED | S_INIT | S_RUNNING)
    if (n > 0 && (!vr || !value)) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_BOOL) {
            log_msg(c, fmi2Error, "logStatusError",
                    "fmi2SetBoolean: no Boolean with value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
        if (!settable(c, BOOL_CAUSALITY[vr[i]])) {
            log_msg(c, fmi2Error, "logStatusError", "fmi2SetBoolean: %s cannot be set now",
                    BOOL_NAME[vr[i]]);
            return fmi2Error;
        }
        /* FMI 2.0 (Model Exchange): discrete inputs change only in event mode;
         * the same value again is no change (importers re-apply all inputs
         * from their root-finding callbacks) */
        if (c->type == fmi2ModelExchange && c->state == S_CONT
            && c->m.b[vr[i]] != (value[i] ? 1 : 0)) {
            log_msg(c, fmi2Error, "logStatusError",
                    "fmi2SetBoolean: %s is a discrete input: change it in event mode "
                    "(fmi2EnterEventMode first), not in continuous-time mode", BOOL_NAME[vr[i]]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < n; i++) c->m.b[vr[i]] = value[i] ? 1 : 0;
    c->m.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    GUARD("fmi2SetInteger", S_INSTANTIATED | S_INIT | S_RUNNING)
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    log_msg(c, fmi2Error, "logStatusError", "fmi2SetInteger: the model has no Integer variables");
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    GUARD("fmi2SetString", S_INSTANTIATED | S_INIT | S_RUNNING)
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    log_msg(c, fmi2Error, "logStatusError", "fmi2SetString: the model has no String variables");
    return fmi2Error;
}

/* ---------- FMU state ---------- */

#define STATE_MAGIC 0x56313553u /* "V15S" */

typedef struct {
    unsigned magic;
    ModelData m;
    State state;
} Snapshot;

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *s) {
    GUARD("fmi2GetFMUstate", S_ANY_ALIVE)
    if (!s) return fmi2Error;
    Snapshot *snap = *s ? (Snapshot *)*s : (Snapshot *)malloc(sizeof(Snapshot));
    if (!snap) return fmi2Error;
    snap->magic = STATE_MAGIC;
    snap->m = c->m;
    snap->state = c->state;
    *s = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate s) {
    GUARD("fmi2SetFMUstate", S_ANY_ALIVE)
    Snapshot *snap = (Snapshot *)s;
    if (!snap || snap->magic != STATE_MAGIC) {
        log_msg(c, fmi2Error, "logStatusError", "fmi2SetFMUstate: not a state of this model");
        return fmi2Error;
    }
    c->m = snap->m;
    c->state = snap->state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *s) {
    GUARD("fmi2FreeFMUstate", S_ANY_ALIVE | S_ERROR)
    if (!s) return fmi2Error;
    free(*s);
    *s = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate s, size_t *size) {
    GUARD("fmi2SerializedFMUstateSize", S_ANY_ALIVE)
    (void)s;
    if (!size) return fmi2Error;
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate s, fmi2Byte bytes[],
                                 size_t size) {
    GUARD("fmi2SerializeFMUstate", S_ANY_ALIVE)
    if (!s || !bytes || size < sizeof(Snapshot)) {
        log_msg(c, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: buffer too small");
        return fmi2Error;
    }
    memcpy(bytes, s, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *s) {
    GUARD("fmi2DeSerializeFMUstate", S_ANY_ALIVE)
    if (!bytes || !s || size != sizeof(Snapshot)
        || ((const Snapshot *)bytes)->magic != STATE_MAGIC) {
        log_msg(c, fmi2Error, "logStatusError",
                "fmi2DeSerializeFMUstate: bytes are not a state of this model");
        return fmi2Error;
    }
    Snapshot *snap = *s ? (Snapshot *)*s : (Snapshot *)malloc(sizeof(Snapshot));
    if (!snap) return fmi2Error;
    memcpy(snap, bytes, sizeof(Snapshot));
    *s = snap;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    GUARD("fmi2GetDirectionalDerivative", S_ANY_ALIVE)
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    log_msg(c, fmi2Error, "logStatusError",
            "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ---------- Model Exchange ---------- */

#define ME_ONLY(fname)                                                                   \
    if (c->type != fmi2ModelExchange) {                                                  \
        log_msg(c, fmi2Error, "logStatusError", "%s: only for Model Exchange", fname);   \
        return fmi2Error;                                                                \
    }

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    GUARD("fmi2EnterEventMode", S_EVENT | S_CONT)
    ME_ONLY("fmi2EnterEventMode")
    c->state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    GUARD("fmi2NewDiscreteStates", S_EVENT)
    ME_ONLY("fmi2NewDiscreteStates")
    if (!info) return fmi2Error;
    int changed = model_update_discrete(&c->m);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    double t_next = 0.0;
    info->nextEventTimeDefined = model_next_event_time(&c->m, &t_next) ? fmi2True : fmi2False;
    info->nextEventTime = t_next;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    GUARD("fmi2EnterContinuousTimeMode", S_EVENT)
    ME_ONLY("fmi2EnterContinuousTimeMode")
    c->state = S_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSet,
                                       fmi2Boolean *enterEvent, fmi2Boolean *terminate) {
    GUARD("fmi2CompletedIntegratorStep", S_CONT)
    ME_ONLY("fmi2CompletedIntegratorStep")
    (void)noSet;
    if (!enterEvent || !terminate) return fmi2Error;
    double dx[N_STATES];
    model_derivatives(&c->m, dx);  /* refresh current commands */
    model_completed_step(&c->m);
    *enterEvent = c->event_pending ? fmi2True : fmi2False;
    c->event_pending = 0;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real t) {
    GUARD("fmi2SetTime", S_EVENT | S_CONT)
    ME_ONLY("fmi2SetTime")
    if (!isfinite(t)) {
        log_msg(c, fmi2Error, "logStatusError", "fmi2SetTime: time is not finite");
        return fmi2Error;
    }
    c->m.time = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    GUARD("fmi2SetContinuousStates", S_CONT)
    ME_ONLY("fmi2SetContinuousStates")
    if (!x || nx != N_STATES) {
        log_msg(c, fmi2Error, "logStatusError", "fmi2SetContinuousStates: expected %d states",
                N_STATES);
        return fmi2Error;
    }
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) {
            log_msg(c, fmi2Error, "logStatusError", "fmi2SetContinuousStates: state %u is not finite",
                    (unsigned)i);
            return fmi2Error;
        }
    model_set_states(&c->m, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    GUARD("fmi2GetDerivatives", S_INIT | S_EVENT | S_CONT | S_TERMINATED)
    ME_ONLY("fmi2GetDerivatives")
    if (!dx || nx != N_STATES) return fmi2Error;
    model_derivatives(&c->m, dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t nz) {
    GUARD("fmi2GetEventIndicators", S_INIT | S_EVENT | S_CONT | S_TERMINATED)
    ME_ONLY("fmi2GetEventIndicators")
    if (!z || nz != N_EVENT_INDICATORS) return fmi2Error;
    model_event_indicators(&c->m, z);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    GUARD("fmi2GetContinuousStates", S_INIT | S_EVENT | S_CONT | S_TERMINATED)
    ME_ONLY("fmi2GetContinuousStates")
    if (!x || nx != N_STATES) return fmi2Error;
    model_get_states(&c->m, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    GUARD("fmi2GetNominalsOfContinuousStates", S_ANY_ALIVE)
    ME_ONLY("fmi2GetNominalsOfContinuousStates")
    if (!x || nx != N_STATES) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return fmi2OK;
}

/* ---------- Co-Simulation ---------- */

#define CS_ONLY(fname)                                                                   \
    if (c->type != fmi2CoSimulation) {                                                   \
        log_msg(c, fmi2Error, "logStatusError", "%s: only for Co-Simulation", fname);    \
        return fmi2Error;                                                                \
    }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    GUARD("fmi2SetRealInputDerivatives", S_INSTANTIATED | S_INIT | S_STEP)
    (void)vr; (void)order; (void)value;
    if (n == 0) return fmi2OK;
    log_msg(c, fmi2Error, "logStatusError",
            "fmi2SetRealInputDerivatives: inputs are held constant over a step");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[], fmi2Real value[]) {
    GUARD("fmi2GetRealOutputDerivatives", S_STEP | S_TERMINATED)
    (void)vr; (void)order; (void)value;
    if (n == 0) return fmi2OK;
    log_msg(c, fmi2Error, "logStatusError", "fmi2GetRealOutputDerivatives: not provided");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    GUARD("fmi2DoStep", S_STEP)
    CS_ONLY("fmi2DoStep")
    (void)noSet;
    if (!isfinite(h) || h < 0.0) {
        log_msg(c, fmi2Error, "logStatusError", "fmi2DoStep: step size %g is not valid", h);
        return fmi2Error;
    }
    if (fabs(t - c->m.time) > 1e-9 * (1.0 + fabs(t))) {
        log_msg(c, fmi2Error, "logStatusError",
                "fmi2DoStep: communication point %.12g differs from the FMU's time %.12g", t,
                c->m.time);
        return fmi2Error;
    }
    model_do_step(&c->m, h);
    for (int s = 0; s < N_STATES; s++)
        if (!isfinite(c->m.r[STATE_VR[s]])) {
            log_msg(c, fmi2Error, "logStatusError", "fmi2DoStep: state %s became non-finite",
                    REAL_NAME[STATE_VR[s]]);
            c->state = S_ERROR;
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    GUARD("fmi2CancelStep", S_STEP)
    log_msg(c, fmi2Error, "logStatusError", "fmi2CancelStep: steps are never asynchronous");
    return fmi2Error;
}

static fmi2Status no_status(Instance *c, const char *fname) {
    log_msg(c, fmi2Discard, "logStatusDiscard", "%s: no asynchronous step status", fname);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *v) {
    GUARD("fmi2GetStatus", S_STEP) (void)s; (void)v;
    return no_status(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *v) {
    GUARD("fmi2GetRealStatus", S_STEP)
    if (s == fmi2LastSuccessfulTime && v) { *v = c->m.time; return fmi2OK; }
    return no_status(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *v) {
    GUARD("fmi2GetIntegerStatus", S_STEP) (void)s; (void)v;
    return no_status(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *v) {
    GUARD("fmi2GetBooleanStatus", S_STEP) (void)s; (void)v;
    return no_status(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *v) {
    GUARD("fmi2GetStringStatus", S_STEP) (void)s; (void)v;
    return no_status(c, "fmi2GetStringStatus");
}
