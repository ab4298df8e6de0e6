/*
 * FMI 3.0 Co-Simulation wrapper over plant_model: argument and state-machine checks, logging,
 * FMU state copy/serialization. Every function of fmi3Functions.h is exported (unprefixed);
 * those this FMU does not support log and return fmi3Error. Real = Float64, Integer = Int32.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "plant_model.h"

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEPPING, MODE_TERMINATED, MODE_ERROR } Mode;
static const char *const MODE_NAMES[] = {
    "Instantiated", "InitializationMode", "StepMode", "Terminated", "Error",
};
#define M_INST (1u << MODE_INSTANTIATED)
#define M_INIT (1u << MODE_INITIALIZATION)
#define M_STEP (1u << MODE_STEPPING)
#define M_TERM (1u << MODE_TERMINATED)
#define M_ERR (1u << MODE_ERROR)
#define M_ANY (M_INST | M_INIT | M_STEP | M_TERM | M_ERR)
#define M_GET (M_INIT | M_STEP | M_TERM | M_ERR)
#define M_SET (M_INST | M_INIT | M_STEP)
#define M_STATE (M_INST | M_INIT | M_STEP | M_TERM)

enum { CAT_EVENTS, CAT_WARNING, CAT_ERROR, CAT_ALL, N_CATEGORIES };
static const char *const CATEGORY_NAMES[N_CATEGORIES] = {
    "logEvents", "logStatusWarning", "logStatusError", "logAll",
};

/* Everything an FMU state must restore: no pointers, so it serializes by copying. */
typedef struct {
    char token[64];
    Mode mode;
    PlantModel model;
} Snapshot;

typedef struct {
    Snapshot s;
    char *name;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_callback;
    int category_on[N_CATEGORIES];
} Instance;

/* ------------------------------------------------------------------ logging and checks */

static void log_message(Instance *c, fmi3Status status, const char *format, ...)
{
    char text[PLANT_MESSAGE_SIZE + 64];
    int category = status == fmi3OK ? CAT_EVENTS : status == fmi3Warning ? CAT_WARNING : CAT_ERROR;
    va_list args;
    if (!c->log_callback || (!c->category_on[category] && !c->category_on[CAT_ALL])) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    c->log_callback(c->environment, status, CATEGORY_NAMES[category], text);
}

static void set_all_categories(Instance *c, int on)
{
    int k;
    for (k = 0; k < N_CATEGORIES; k++) c->category_on[k] = on;
}

static int mode_allowed(Instance *c, const char *function, unsigned int allowed)
{
    if (!c) return 0;
    if (allowed & (1u << c->s.mode)) return 1;
    log_message(c, fmi3Error, "%s called in state %s", function, MODE_NAMES[c->s.mode]);
    return 0;
}

#define ENSURE(function, allowed) \
    do { if (!mode_allowed(c, function, allowed)) return fmi3Error; } while (0)

static fmi3Status unsupported(fmi3Instance instance, const char *function, const char *why)
{
    Instance *c = (Instance *)instance;
    if (c) log_message(c, fmi3Error, "%s is not supported (%s)", function, why);
    return fmi3Error;
}

static fmi3Status model_failed(Instance *c, const char *function)
{
    log_message(c, fmi3Error, "%s: %s", function, c->s.model.message);
    c->s.mode = MODE_ERROR;
    return fmi3Error;
}

static int known_vr(Instance *c, const char *function, fmi3ValueReference vr)
{
    if (vr <= PLANT_VR_MAX) return 1;
    log_message(c, fmi3Error, "%s: unknown value reference %u", function, (unsigned int)vr);
    return 0;
}

/* Every variable is a scalar: one value per value reference. */
static int scalar_counts(Instance *c, const char *function, size_t nvr, size_t nValues)
{
    if (nvr == nValues) return 1;
    log_message(c, fmi3Error, "%s: %u value references but %u values (all variables are scalars)",
                function, (unsigned int)nvr, (unsigned int)nValues);
    return 0;
}

/* ------------------------------------------------------------------ common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    int k;
    if (!c) return fmi3Error;
    if (nCategories == 0) {
        set_all_categories(c, loggingOn);
        return fmi3OK;
    }
    for (i = 0; i < nCategories; i++) {
        for (k = 0; k < N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], CATEGORY_NAMES[k]) == 0) break;
        if (k == N_CATEGORIES) {
            log_message(c, fmi3Error, "fmi3SetDebugLogging: unknown log category '%s'",
                        categories[i] ? categories[i] : "(null)");
            return fmi3Error;
        }
        if (k == CAT_ALL) set_all_categories(c, loggingOn);
        else c->category_on[k] = loggingOn;
    }
    return fmi3OK;
}

static void refuse(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage, const char *text)
{
    if (logMessage) logMessage(environment, fmi3Error, "logStatusError", text);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    refuse(instanceEnvironment, logMessage,
           "fmi3InstantiateModelExchange: sqs_plant supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse(instanceEnvironment, logMessage,
           "fmi3InstantiateScheduledExecution: sqs_plant supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    const char *name = instanceName ? instanceName : "";
    char text[2 * PLANT_MESSAGE_SIZE];
    Instance *c;
    size_t n;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; /* never returns early */
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, PLANT_GUID) != 0) {
        snprintf(text, sizeof text, "fmi3InstantiateCoSimulation: instantiationToken mismatch: this binary "
                 "is %s, the caller passed %.80s (modelDescription.xml and binary from different builds?)",
                 PLANT_GUID, instantiationToken ? instantiationToken : "(null)");
        refuse(instanceEnvironment, logMessage, text);
        return NULL;
    }
    if (eventModeUsed) {
        refuse(instanceEnvironment, logMessage,
               "fmi3InstantiateCoSimulation: eventModeUsed=true but the FMU has hasEventMode=false");
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    n = strlen(name) + 1;
    c->name = (char *)malloc(n);
    if (!c->name) {
        free(c);
        return NULL;
    }
    memcpy(c->name, name, n);
    c->environment = instanceEnvironment;
    c->log_callback = logMessage;
    set_all_categories(c, loggingOn);
    c->category_on[CAT_ERROR] = 1; /* errors explain an fmi3Error; off only via fmi3SetDebugLogging */
    strncpy(c->s.token, PLANT_GUID, sizeof c->s.token - 1);
    plant_set_defaults(&c->s.model);
    c->s.mode = MODE_INSTANTIATED;
    log_message(c, fmi3OK, "fmi3InstantiateCoSimulation: instance '%s' created", name);
    return c;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *c = (Instance *)instance;
    (void)toleranceDefined; (void)tolerance; /* fixed-step RK4: no tolerance */
    (void)stopTimeDefined; (void)stopTime;
    ENSURE("fmi3EnterInitializationMode", M_INST);
    if (!isfinite(startTime)) {
        log_message(c, fmi3Error, "fmi3EnterInitializationMode: startTime must be finite");
        return fmi3Error;
    }
    c->s.model.start_time = startTime;
    c->s.mode = MODE_INITIALIZATION;
    log_message(c, fmi3OK, "fmi3EnterInitializationMode at t = %g", startTime);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi3ExitInitializationMode", M_INIT);
    if (plant_initialize(&c->s.model, c->s.model.start_time)) return model_failed(c, "fmi3ExitInitializationMode");
    c->s.mode = MODE_STEPPING; /* no event mode: straight to Step Mode */
    log_message(c, fmi3OK, "fmi3ExitInitializationMode: t = %g", plant_time(&c->s.model));
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { return unsupported(c, "fmi3EnterEventMode", "hasEventMode=false"); }

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi3Terminate", M_STEP);
    c->s.mode = MODE_TERMINATED;
    log_message(c, fmi3OK, "fmi3Terminate at t = %g", plant_time(&c->s.model));
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi3Reset", M_ANY);
    plant_set_defaults(&c->s.model);
    c->s.mode = MODE_INSTANTIATED;
    log_message(c, fmi3OK, "fmi3Reset");
    return fmi3OK;
}

/* ------------------------------------------------------------------ get and set */

/* In initialization mode the outputs are those of the initial state and current parameters. */
static fmi3Status refresh_initial_outputs(Instance *c, const char *function)
{
    PlantModel trial;
    if (c->s.mode != MODE_INITIALIZATION) return fmi3OK;
    memcpy(&trial, &c->s.model, sizeof trial);
    if (plant_initialize(&trial, trial.start_time)) {
        log_message(c, fmi3Error, "%s: %s", function, trial.message);
        return fmi3Error;
    }
    memcpy(&c->s.model, &trial, sizeof trial);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi3GetFloat64", M_GET);
    if (!scalar_counts(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences > 0 && refresh_initial_outputs(c, "fmi3GetFloat64")) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        double *slot;
        if (!known_vr(c, "fmi3GetFloat64", vr)) return fmi3Error;
        if (vr == VR_time) {
            values[i] = plant_time(&c->s.model);
            continue;
        }
        slot = plant_real_slot(&c->s.model, vr);
        if (!slot) {
            log_message(c, fmi3Error, "fmi3GetFloat64: %s is not a Float64 variable", plant_var_name(vr));
            return fmi3Error;
        }
        values[i] = *slot;
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi3GetInt32", M_GET);
    if (!scalar_counts(c, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences > 0 && refresh_initial_outputs(c, "fmi3GetInt32")) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        int v;
        if (!known_vr(c, "fmi3GetInt32", valueReferences[i])) return fmi3Error;
        if (plant_get_integer(&c->s.model, valueReferences[i], &v)) {
            log_message(c, fmi3Error, "fmi3GetInt32: %s is not an Int32 variable",
                        plant_var_name(valueReferences[i]));
            return fmi3Error;
        }
        values[i] = v;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi3GetBoolean", M_GET);
    if (!scalar_counts(c, "fmi3GetBoolean", nValueReferences, nValues)) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        int *slot;
        if (!known_vr(c, "fmi3GetBoolean", valueReferences[i])) return fmi3Error;
        slot = plant_boolean_slot(&c->s.model, valueReferences[i]);
        if (!slot) {
            log_message(c, fmi3Error, "fmi3GetBoolean: %s is not a Boolean variable",
                        plant_var_name(valueReferences[i]));
            return fmi3Error;
        }
        values[i] = *slot ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

/* Parameters are fixed: settable only before fmi3ExitInitializationMode; inputs always. */
static int settable(Instance *c, const char *function, fmi3ValueReference vr)
{
    PlantCausality causality;
    if (!known_vr(c, function, vr)) return 0;
    causality = PLANT_VARS[vr].causality;
    if (causality == PLANT_INPUT) return 1;
    if (causality == PLANT_PARAMETER) {
        if (c->s.mode == MODE_INSTANTIATED || c->s.mode == MODE_INITIALIZATION) return 1;
        log_message(c, fmi3Error, "%s: parameter %s is fixed; set it before fmi3ExitInitializationMode "
                    "(called in state %s)", function, PLANT_VARS[vr].name, MODE_NAMES[c->s.mode]);
        return 0;
    }
    log_message(c, fmi3Error, "%s: %s is an %s and cannot be set", function, PLANT_VARS[vr].name,
                causality == PLANT_OUTPUT ? "output" : "independent variable");
    return 0;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi3SetFloat64", M_SET);
    if (!scalar_counts(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        double *slot;
        if (!settable(c, "fmi3SetFloat64", valueReferences[i])) return fmi3Error;
        slot = plant_real_slot(&c->s.model, valueReferences[i]);
        if (!slot) {
            log_message(c, fmi3Error, "fmi3SetFloat64: %s is not a Float64 variable",
                        plant_var_name(valueReferences[i]));
            return fmi3Error;
        }
        *slot = values[i];
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    Instance *c = (Instance *)instance;
    (void)values;
    ENSURE("fmi3SetInt32", M_SET);
    if (!scalar_counts(c, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    if (!settable(c, "fmi3SetInt32", valueReferences[0])) return fmi3Error;
    log_message(c, fmi3Error, "fmi3SetInt32: %s is not an Int32 variable", plant_var_name(valueReferences[0]));
    return fmi3Error;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    Instance *c = (Instance *)instance;
    size_t i;
    ENSURE("fmi3SetBoolean", M_SET);
    if (!scalar_counts(c, "fmi3SetBoolean", nValueReferences, nValues)) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        int *slot;
        if (!settable(c, "fmi3SetBoolean", valueReferences[i])) return fmi3Error;
        slot = plant_boolean_slot(&c->s.model, valueReferences[i]);
        if (!slot) {
            log_message(c, fmi3Error, "fmi3SetBoolean: %s is not a Boolean variable",
                        plant_var_name(valueReferences[i]));
            return fmi3Error;
        }
        *slot = values[i] ? 1 : 0;
    }
    return fmi3OK;
}

/* Types this FMU has no variables of: an empty call is fine, anything else is an error. */
static fmi3Status no_such_type(fmi3Instance instance, const char *function, unsigned int allowed, size_t n)
{
    Instance *c = (Instance *)instance;
    ENSURE(function, allowed);
    if (n == 0) return fmi3OK;
    log_message(c, fmi3Error, "%s: the FMU has no variables of this type", function);
    return fmi3Error;
}

#define NO_GET(Name, Type) \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, Type values[], size_t nValues) \
    { \
        (void)valueReferences; (void)values; (void)nValues; \
        return no_such_type(instance, "fmi3Get" #Name, M_GET, nValueReferences); \
    }
#define NO_SET(Name, Type) \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const Type values[], size_t nValues) \
    { \
        (void)valueReferences; (void)values; (void)nValues; \
        return no_such_type(instance, "fmi3Set" #Name, M_SET, nValueReferences); \
    }

NO_GET(Float32, fmi3Float32)
NO_GET(Int8, fmi3Int8)
NO_GET(UInt8, fmi3UInt8)
NO_GET(Int16, fmi3Int16)
NO_GET(UInt16, fmi3UInt16)
NO_GET(UInt32, fmi3UInt32)
NO_GET(Int64, fmi3Int64)
NO_GET(UInt64, fmi3UInt64)
NO_GET(String, fmi3String)
NO_SET(Float32, fmi3Float32)
NO_SET(Int8, fmi3Int8)
NO_SET(UInt8, fmi3UInt8)
NO_SET(Int16, fmi3Int16)
NO_SET(UInt16, fmi3UInt16)
NO_SET(UInt32, fmi3UInt32)
NO_SET(Int64, fmi3Int64)
NO_SET(UInt64, fmi3UInt64)
NO_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, "fmi3GetBinary", M_GET, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues)
{
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, "fmi3SetBinary", M_SET, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences; (void)values;
    return no_such_type(instance, "fmi3GetClock", M_GET, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences; (void)values;
    return no_such_type(instance, "fmi3SetClock", M_SET, nValueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies=false");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(c, "fmi3GetVariableDependencies", "providesPerElementDependencies=false");
}

/* ------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    Instance *c = (Instance *)instance;
    Snapshot *saved;
    ENSURE("fmi3GetFMUState", M_STATE);
    if (!FMUState) return fmi3Error;
    saved = (Snapshot *)*FMUState;
    if (!saved) saved = (Snapshot *)calloc(1, sizeof *saved);
    if (!saved) {
        log_message(c, fmi3Error, "fmi3GetFMUState: out of memory");
        return fmi3Error;
    }
    memcpy(saved, &c->s, sizeof *saved);
    *FMUState = saved;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi3SetFMUState", M_STATE);
    if (!FMUState) {
        log_message(c, fmi3Error, "fmi3SetFMUState: FMUState is NULL");
        return fmi3Error;
    }
    memcpy(&c->s, FMUState, sizeof c->s);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    if (!instance) return fmi3Error;
    if (FMUState && *FMUState) {
        free(*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    Instance *c = (Instance *)instance;
    (void)FMUState;
    ENSURE("fmi3SerializedFMUStateSize", M_STATE);
    *size = sizeof(Snapshot);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    Instance *c = (Instance *)instance;
    ENSURE("fmi3SerializeFMUState", M_STATE);
    if (!FMUState || size < sizeof(Snapshot)) {
        log_message(c, fmi3Error, "fmi3SerializeFMUState: need a state and %u bytes, got %u",
                    (unsigned int)sizeof(Snapshot), (unsigned int)size);
        return fmi3Error;
    }
    memcpy(serializedState, FMUState, sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    Instance *c = (Instance *)instance;
    Snapshot *saved;
    ENSURE("fmi3DeserializeFMUState", M_STATE);
    if (size != sizeof(Snapshot) || strncmp(((const Snapshot *)(const void *)serializedState)->token,
                                            PLANT_GUID, sizeof saved->token) != 0) {
        log_message(c, fmi3Error, "fmi3DeserializeFMUState: the bytes are not a state of this FMU "
                    "(size %u, expected %u, or another token)", (unsigned int)size, (unsigned int)sizeof(Snapshot));
        return fmi3Error;
    }
    saved = (Snapshot *)*FMUState;
    if (!saved) saved = (Snapshot *)calloc(1, sizeof *saved);
    if (!saved) return fmi3Error;
    memcpy(saved, serializedState, sizeof *saved);
    *FMUState = saved;
    return fmi3OK;
}

/* ------------------------------------------------------------------ derivatives (unsupported) */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(c, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives=false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(c, "fmi3GetAdjointDerivative", "providesAdjointDerivatives=false");
}

/* ------------------------------------------------------------------ configuration, clocks, events */

#define NO_CLOCKS "the FMU has no clocks"

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    return unsupported(c, "fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    return unsupported(c, "fmi3EvaluateDiscreteStates", "hasEventMode=false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(c, "fmi3UpdateDiscreteStates", "hasEventMode=false");
}

/* ------------------------------------------------------------------ model exchange (unsupported) */

#define ME_ONLY "Model Exchange; this is a Co-Simulation FMU"

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterContinuousTimeMode", ME_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(c, "fmi3CompletedIntegratorStep", ME_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    (void)time;
    return unsupported(c, "fmi3SetTime", ME_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(c, "fmi3SetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(c, "fmi3GetContinuousStateDerivatives", ME_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(c, "fmi3GetEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(c, "fmi3GetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(c, "fmi3GetNominalsOfContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(c, "fmi3GetNumberOfEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(c, "fmi3GetNumberOfContinuousStates", ME_ONLY);
}

/* ------------------------------------------------------------------ co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterStepMode", "no event mode: fmi3ExitInitializationMode enters Step Mode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(c, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder=0");
}

/* The master's time must be the FMU's own time (up to float noise of a sum of steps). */
static int time_matches(double master, double own)
{
    return fabs(master - own) <= 1e-9 * fmax(1.0, fabs(own));
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    Instance *c = (Instance *)instance;
    fmi3Status status = fmi3OK;
    double own;
    (void)noSetFMUStatePriorToCurrentPoint;
    ENSURE("fmi3DoStep", M_STEP);
    own = plant_time(&c->s.model);
    if (!time_matches(currentCommunicationPoint, own)) {
        log_message(c, fmi3Error, "fmi3DoStep: currentCommunicationPoint %.17g differs from the FMU "
                    "time %.17g", currentCommunicationPoint, own);
        status = fmi3Error;
    } else if (plant_advance(&c->s.model, communicationStepSize)) {
        status = model_failed(c, "fmi3DoStep");
    }
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = plant_time(&c->s.model);
    return status;
}

/* ------------------------------------------------------------------ scheduled execution (unsupported) */

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition", "Scheduled Execution is not provided");
}
