/*
 * FMI 2.0 Co-Simulation wrapper over plant_model: argument and state-machine checks, logging,
 * FMU state copy/serialization. Every function of fmi2Functions.h is exported (unprefixed);
 * those this FMU does not support log and return fmi2Error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "plant_model.h"

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEPPING, MODE_TERMINATED, MODE_ERROR } Mode;
static const char *const MODE_NAMES[] = {
    "Instantiated", "InitializationMode", "StepComplete", "Terminated", "Error",
};
#define M_INST (1u << MODE_INSTANTIATED)
#define M_INIT (1u << MODE_INITIALIZATION)
#define M_STEP (1u << MODE_STEPPING)
#define M_TERM (1u << MODE_TERMINATED)
#define M_ERR (1u << MODE_ERROR)
#define M_ANY (M_INST | M_INIT | M_STEP | M_TERM | M_ERR)
#define M_GET (M_INIT | M_STEP | M_TERM | M_ERR)

enum { CAT_EVENTS, CAT_WARNING, CAT_ERROR, CAT_ALL, N_CATEGORIES };
static const char *const CATEGORY_NAMES[N_CATEGORIES] = {
    "logEvents", "logStatusWarning", "logStatusError", "logAll",
};

/* Everything an FMU state must restore: no pointers, so it serializes by copying. */
typedef struct {
    char guid[64];
    Mode mode;
    PlantModel model;
} Snapshot;

typedef struct {
    Snapshot s;
    char *name;
    fmi2CallbackFunctions cb;
    int category_on[N_CATEGORIES];
} Instance;

/* ------------------------------------------------------------------ memory and logging */

static void *allocate(const fmi2CallbackFunctions *cb, size_t size)
{
    return cb->allocateMemory ? cb->allocateMemory(1, size) : calloc(1, size);
}

static void release(const fmi2CallbackFunctions *cb, void *p)
{
    if (!p) return;
    if (cb->freeMemory) cb->freeMemory(p); else free(p);
}

/* The FMI 2 logger takes a printf format: pass the finished text with '%' doubled. */
static void send_log(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                     const char *category, const char *text)
{
    char escaped[2 * PLANT_MESSAGE_SIZE + 64];
    size_t i, j = 0;
    if (!cb->logger) return;
    for (i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    cb->logger(cb->componentEnvironment, name, status, category, escaped);
}

static void log_message(Instance *c, fmi2Status status, const char *format, ...)
{
    char text[PLANT_MESSAGE_SIZE + 64];
    int category = status == fmi2OK ? CAT_EVENTS : status == fmi2Warning ? CAT_WARNING : CAT_ERROR;
    va_list args;
    if (!c->category_on[category] && !c->category_on[CAT_ALL]) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    send_log(&c->cb, c->name, status, CATEGORY_NAMES[category], text);
}

/* Errors are logged unless switched off with fmi2SetDebugLogging; the rest only when on. */
static void set_all_categories(Instance *c, int on)
{
    int k;
    for (k = 0; k < N_CATEGORIES; k++) c->category_on[k] = on;
}

static int mode_allowed(Instance *c, const char *function, unsigned int allowed)
{
    if (!c) return 0;
    if (allowed & (1u << c->s.mode)) return 1;
    log_message(c, fmi2Error, "%s called in state %s", function, MODE_NAMES[c->s.mode]);
    return 0;
}

#define ENSURE(function, allowed) \
    do { if (!mode_allowed(c, function, allowed)) return fmi2Error; } while (0)

static fmi2Status unsupported(fmi2Component instance, const char *function, const char *why)
{
    Instance *c = (Instance *)instance;
    if (c) log_message(c, fmi2Error, "%s is not supported (%s)", function, why);
    return fmi2Error;
}

static fmi2Status model_failed(Instance *c, const char *function)
{
    log_message(c, fmi2Error, "%s: %s", function, c->s.model.message);
    c->s.mode = MODE_ERROR;
    return fmi2Error;
}

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component instance, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    int k;
    if (!c) return fmi2Error;
    if (nCategories == 0) {
        set_all_categories(c, loggingOn != fmi2False);
        return fmi2OK;
    }
    for (i = 0; i < nCategories; i++) {
        for (k = 0; k < N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], CATEGORY_NAMES[k]) == 0) break;
        if (k == N_CATEGORIES) {
            log_message(c, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s'",
                        categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
        if (k == CAT_ALL) set_all_categories(c, loggingOn != fmi2False);
        else c->category_on[k] = loggingOn != fmi2False;
    }
    return fmi2OK;
}

static char *copy_string(const fmi2CallbackFunctions *cb, const char *text)
{
    size_t n = strlen(text) + 1;
    char *copy = (char *)allocate(cb, n);
    if (copy) memcpy(copy, text, n);
    return copy;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const char *name = instanceName ? instanceName : "";
    char text[2 * PLANT_MESSAGE_SIZE];
    Instance *c;
    (void)fmuResourceLocation; /* the FMU has no resources */
    (void)visible;
    if (!functions) return NULL;
    if (fmuType != fmi2CoSimulation) {
        send_log(functions, name, fmi2Error, "logStatusError",
                 "fmi2Instantiate: sqs_plant supports Co-Simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, PLANT_GUID) != 0) {
        snprintf(text, sizeof text, "fmi2Instantiate: GUID mismatch: this binary is %s, the caller "
                 "passed %.80s (modelDescription.xml and binary from different builds?)",
                 PLANT_GUID, fmuGUID ? fmuGUID : "(null)");
        send_log(functions, name, fmi2Error, "logStatusError", text);
        return NULL;
    }
    c = (Instance *)allocate(functions, sizeof *c);
    if (!c) return NULL;
    memset(c, 0, sizeof *c);
    c->cb = *functions;
    c->name = copy_string(functions, name);
    if (!c->name) {
        release(functions, c);
        return NULL;
    }
    set_all_categories(c, loggingOn != fmi2False);
    c->category_on[CAT_ERROR] = 1;
    strncpy(c->s.guid, PLANT_GUID, sizeof c->s.guid - 1);
    plant_set_defaults(&c->s.model);
    c->s.mode = MODE_INSTANTIATED;
    log_message(c, fmi2OK, "fmi2Instantiate: instance '%s' created", name);
    return c;
}

void fmi2FreeInstance(fmi2Component instance)
{
    Instance *c = (Instance *)instance;
    fmi2CallbackFunctions cb;
    if (!c) return;
    cb = c->cb;
    release(&cb, c->name);
    release(&cb, c);
}

fmi2Status fmi2SetupExperiment(fmi2Component instance, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *c = (Instance *)instance;
    (void)toleranceDefined; (void)tolerance; /* fixed-step RK4: no tolerance */
    (void)stopTimeDefined; (void)stopTime;
    ENSURE("fmi2SetupExperiment", M_INST);
    if (!isfinite(startTime)) {
        log_message(c, fmi2Error, "fmi2SetupExperiment: startTime must be finite");
        return fmi2Error;
    }
    c->s.model.start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component instance)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2EnterInitializationMode", M_INST);
    c->s.mode = MODE_INITIALIZATION;
    log_message(c, fmi2OK, "fmi2EnterInitializationMode");
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component instance)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2ExitInitializationMode", M_INIT);
    if (plant_initialize(&c->s.model, c->s.model.start_time)) return model_failed(c, "fmi2ExitInitializationMode");
    c->s.mode = MODE_STEPPING;
    log_message(c, fmi2OK, "fmi2ExitInitializationMode: t = %g", plant_time(&c->s.model));
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component instance)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2Terminate", M_STEP);
    c->s.mode = MODE_TERMINATED;
    log_message(c, fmi2OK, "fmi2Terminate at t = %g", plant_time(&c->s.model));
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component instance)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2Reset", M_ANY);
    plant_set_defaults(&c->s.model);
    c->s.mode = MODE_INSTANTIATED;
    log_message(c, fmi2OK, "fmi2Reset");
    return fmi2OK;
}

/* ------------------------------------------------------------------ get and set */

static int known_vr(Instance *c, const char *function, fmi2ValueReference vr)
{
    if (vr <= PLANT_VR_MAX) return 1;
    log_message(c, fmi2Error, "%s: unknown value reference %u", function, (unsigned int)vr);
    return 0;
}

/* In initialization mode the outputs are those of the initial state and current parameters. */
static fmi2Status refresh_initial_outputs(Instance *c, const char *function)
{
    PlantModel trial;
    if (c->s.mode != MODE_INITIALIZATION) return fmi2OK;
    memcpy(&trial, &c->s.model, sizeof trial);
    if (plant_initialize(&trial, trial.start_time)) {
        log_message(c, fmi2Error, "%s: %s", function, trial.message);
        return fmi2Error;
    }
    memcpy(&c->s.model, &trial, sizeof trial);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi2GetReal", M_GET);
    if (nvr > 0 && refresh_initial_outputs(c, "fmi2GetReal")) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        double *slot;
        if (!known_vr(c, "fmi2GetReal", vr[i])) return fmi2Error;
        if (vr[i] == VR_time) {
            value[i] = plant_time(&c->s.model);
            continue;
        }
        slot = plant_real_slot(&c->s.model, vr[i]);
        if (!slot) {
            log_message(c, fmi2Error, "fmi2GetReal: %s is not a Real variable", plant_var_name(vr[i]));
            return fmi2Error;
        }
        value[i] = *slot;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi2GetInteger", M_GET);
    if (nvr > 0 && refresh_initial_outputs(c, "fmi2GetInteger")) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int v;
        if (!known_vr(c, "fmi2GetInteger", vr[i])) return fmi2Error;
        if (plant_get_integer(&c->s.model, vr[i], &v)) {
            log_message(c, fmi2Error, "fmi2GetInteger: %s is not an Integer variable", plant_var_name(vr[i]));
            return fmi2Error;
        }
        value[i] = v;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi2GetBoolean", M_GET);
    for (i = 0; i < nvr; i++) {
        int *slot;
        if (!known_vr(c, "fmi2GetBoolean", vr[i])) return fmi2Error;
        slot = plant_boolean_slot(&c->s.model, vr[i]);
        if (!slot) {
            log_message(c, fmi2Error, "fmi2GetBoolean: %s is not a Boolean variable", plant_var_name(vr[i]));
            return fmi2Error;
        }
        value[i] = *slot ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *c = (Instance *)instance;
    (void)vr; (void)value;
    ENSURE("fmi2GetString", M_GET);
    if (nvr == 0) return fmi2OK;
    log_message(c, fmi2Error, "fmi2GetString: the FMU has no String variables");
    return fmi2Error;
}

/* Parameters are fixed: settable only before fmi2ExitInitializationMode; inputs always. */
static int settable(Instance *c, const char *function, fmi2ValueReference vr)
{
    PlantCausality causality;
    if (!known_vr(c, function, vr)) return 0;
    causality = PLANT_VARS[vr].causality;
    if (causality == PLANT_INPUT) return 1;
    if (causality == PLANT_PARAMETER) {
        if (c->s.mode == MODE_INSTANTIATED || c->s.mode == MODE_INITIALIZATION) return 1;
        log_message(c, fmi2Error, "%s: parameter %s is fixed; set it before fmi2ExitInitializationMode "
                    "(called in state %s)", function, PLANT_VARS[vr].name, MODE_NAMES[c->s.mode]);
        return 0;
    }
    log_message(c, fmi2Error, "%s: %s is an %s and cannot be set", function, PLANT_VARS[vr].name,
                causality == PLANT_OUTPUT ? "output" : "independent variable");
    return 0;
}

fmi2Status fmi2SetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi2SetReal", M_INST | M_INIT | M_STEP);
    for (i = 0; i < nvr; i++) {
        double *slot;
        if (!settable(c, "fmi2SetReal", vr[i])) return fmi2Error;
        slot = plant_real_slot(&c->s.model, vr[i]);
        if (!slot) {
            log_message(c, fmi2Error, "fmi2SetReal: %s is not a Real variable", plant_var_name(vr[i]));
            return fmi2Error;
        }
        *slot = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    Instance *c = (Instance *)instance;
    (void)value;
    ENSURE("fmi2SetInteger", M_INST | M_INIT | M_STEP);
    if (nvr == 0) return fmi2OK;
    if (!settable(c, "fmi2SetInteger", vr[0])) return fmi2Error;
    log_message(c, fmi2Error, "fmi2SetInteger: %s is not an Integer variable", plant_var_name(vr[0]));
    return fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi2SetBoolean", M_INST | M_INIT | M_STEP);
    for (i = 0; i < nvr; i++) {
        int *slot;
        if (!settable(c, "fmi2SetBoolean", vr[i])) return fmi2Error;
        slot = plant_boolean_slot(&c->s.model, vr[i]);
        if (!slot) {
            log_message(c, fmi2Error, "fmi2SetBoolean: %s is not a Boolean variable", plant_var_name(vr[i]));
            return fmi2Error;
        }
        *slot = value[i] != fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    Instance *c = (Instance *)instance;
    (void)vr; (void)value;
    ENSURE("fmi2SetString", M_INST | M_INIT | M_STEP);
    if (nvr == 0) return fmi2OK;
    log_message(c, fmi2Error, "fmi2SetString: the FMU has no String variables");
    return fmi2Error;
}

/* ------------------------------------------------------------------ FMU state */

#define M_STATE (M_INST | M_INIT | M_STEP | M_TERM)

fmi2Status fmi2GetFMUstate(fmi2Component instance, fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)instance;
    Snapshot *saved;
    ENSURE("fmi2GetFMUstate", M_STATE);
    if (!FMUstate) return fmi2Error;
    saved = (Snapshot *)*FMUstate;
    if (!saved) {
        saved = (Snapshot *)allocate(&c->cb, sizeof *saved);
        if (!saved) {
            log_message(c, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    memcpy(saved, &c->s, sizeof *saved);
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component instance, fmi2FMUstate FMUstate)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2SetFMUstate", M_STATE);
    if (!FMUstate) {
        log_message(c, fmi2Error, "fmi2SetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    memcpy(&c->s, FMUstate, sizeof c->s);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component instance, fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)instance;
    if (!c) return fmi2Error;
    if (FMUstate && *FMUstate) {
        release(&c->cb, *FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component instance, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *c = (Instance *)instance;
    (void)FMUstate;
    ENSURE("fmi2SerializedFMUstateSize", M_STATE);
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component instance, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2SerializeFMUstate", M_STATE);
    if (!FMUstate || size < sizeof(Snapshot)) {
        log_message(c, fmi2Error, "fmi2SerializeFMUstate: need a state and %u bytes, got %u",
                    (unsigned int)sizeof(Snapshot), (unsigned int)size);
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component instance, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)instance;
    Snapshot *saved;
    ENSURE("fmi2DeSerializeFMUstate", M_STATE);
    if (size != sizeof(Snapshot) || strncmp(((const Snapshot *)(const void *)serializedState)->guid,
                                            PLANT_GUID, sizeof saved->guid) != 0) {
        log_message(c, fmi2Error, "fmi2DeSerializeFMUstate: the bytes are not a state of this FMU "
                    "(size %u, expected %u, or another GUID)", (unsigned int)size, (unsigned int)sizeof(Snapshot));
        return fmi2Error;
    }
    saved = (Snapshot *)*FMUstate;
    if (!saved) saved = (Snapshot *)allocate(&c->cb, sizeof *saved);
    if (!saved) return fmi2Error;
    memcpy(saved, serializedState, sizeof *saved);
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative=false");
}

/* ------------------------------------------------------------------ model exchange (unsupported) */

#define ME_ONLY "Model Exchange; this is a Co-Simulation FMU"

fmi2Status fmi2EnterEventMode(fmi2Component c) { return unsupported(c, "fmi2EnterEventMode", ME_ONLY); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    (void)eventInfo;
    return unsupported(c, "fmi2NewDiscreteStates", ME_ONLY);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return unsupported(c, "fmi2EnterContinuousTimeMode", ME_ONLY);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(c, "fmi2CompletedIntegratorStep", ME_ONLY);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    (void)time;
    return unsupported(c, "fmi2SetTime", ME_ONLY);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(c, "fmi2SetContinuousStates", ME_ONLY);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    (void)derivatives; (void)nx;
    return unsupported(c, "fmi2GetDerivatives", ME_ONLY);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators; (void)ni;
    return unsupported(c, "fmi2GetEventIndicators", ME_ONLY);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(c, "fmi2GetContinuousStates", ME_ONLY);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    (void)x_nominal; (void)nx;
    return unsupported(c, "fmi2GetNominalsOfContinuousStates", ME_ONLY);
}

/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs=false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder=0");
}

/* The master's time must be the FMU's own time (up to float noise of a sum of steps). */
static int time_matches(double master, double own)
{
    return fabs(master - own) <= 1e-9 * fmax(1.0, fabs(own));
}

fmi2Status fmi2DoStep(fmi2Component instance, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *c = (Instance *)instance;
    double own;
    (void)noSetFMUStatePriorToCurrentPoint;
    ENSURE("fmi2DoStep", M_STEP);
    own = plant_time(&c->s.model);
    if (!time_matches(currentCommunicationPoint, own)) {
        log_message(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint %.17g differs from the FMU "
                    "time %.17g", currentCommunicationPoint, own);
        return fmi2Error;
    }
    if (plant_advance(&c->s.model, communicationStepSize)) return model_failed(c, "fmi2DoStep");
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep", "doStep is synchronous");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus", "doStep never returns fmi2Pending");
}

fmi2Status fmi2GetRealStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2GetRealStatus", M_STEP | M_TERM | M_ERR);
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime");
    *value = plant_time(&c->s.model);
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus", "no integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi2GetBooleanStatus", M_STEP | M_TERM | M_ERR);
    if (s != fmi2Terminated) return unsupported(c, "fmi2GetBooleanStatus", "only fmi2Terminated");
    *value = fmi2False; /* the plant never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus", "no string status");
}
