/*
 * FMI 2.0 Co-Simulation API of the plant: each exported function maps its arguments onto the
 * shared instance layer (fmi_instance.c: modes, checks, logging, FMU state) over the model
 * (plant_model.c). What is FMI 2's own lives here: the callbacks (logger, memory), the
 * instantiation checks and the names in messages. Every function of fmi2Functions.h is
 * exported (unprefixed); those this FMU does not support log and return fmi2Error.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi_instance.h"

/* fmi2Status and FiStatus share their values; the value reference types are the same. */
typedef char status_values_match[(fmi2OK == (int)FI_OK && fmi2Warning == (int)FI_WARNING
                                  && fmi2Discard == (int)FI_DISCARD && fmi2Error == (int)FI_ERROR
                                  && fmi2Fatal == (int)FI_FATAL) ? 1 : -1];
#define S(status) ((fmi2Status)(status))

typedef struct {
    FiInstance fi; /* first: an Instance * is an FiInstance * */
    fmi2CallbackFunctions cb;
} Instance;

/* ------------------------------------------------------------------ callbacks */

static void *allocate(const fmi2CallbackFunctions *cb, size_t size)
{
    return cb->allocateMemory ? cb->allocateMemory(1, size) : calloc(1, size);
}

static void release(const fmi2CallbackFunctions *cb, void *p)
{
    fmi2CallbackFreeMemory free_memory = cb->freeMemory; /* read before p (maybe cb's owner) goes */
    if (!p) return;
    if (free_memory) free_memory(p); else free(p);
}

/* The FMI 2 logger takes a printf format: pass the finished text with '%' doubled. */
static void send_log(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                     const char *category, const char *text)
{
    char escaped[4 * PLANT_MESSAGE_SIZE + 64];
    size_t i, j = 0;
    if (!cb->logger) return;
    for (i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    cb->logger(cb->componentEnvironment, name, status, category, escaped);
}

static const fmi2CallbackFunctions *callbacks(const FiInstance *c)
{
    return &((const Instance *)(const void *)c)->cb;
}

static void api_log(const FiInstance *c, FiStatus status, const char *category, const char *text)
{
    send_log(callbacks(c), c->name, S(status), category, text);
}

static void *api_allocate(const FiInstance *c, size_t size) { return allocate(callbacks(c), size); }

static void api_release(const FiInstance *c, void *p) { release(callbacks(c), p); }

static const FiApi FMI2_API = {
    .step_mode_name = "StepComplete",
    .real_type = "Real",
    .integer_type = "Integer",
    .exit_initialization = "fmi2ExitInitializationMode",
    .vr_argument = "vr",
    .values_argument = "value",
    .state_argument = "FMUstate",
    .c99_boolean = 0,
    .log = api_log,
    .allocate = api_allocate,
    .release = api_release,
};

static fmi2Status unsupported(fmi2Component c, const char *function, const char *why)
{
    return S(fi_unsupported(c, function, why));
}

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    return S(fi_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn != fmi2False, nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const char *name = instanceName ? instanceName : "";
    char text[2 * PLANT_MESSAGE_SIZE];
    Instance *c;
#ifndef FI_MODEL_RESOURCES
    (void)fmuResourceLocation; /* the plant has no resources */
#endif
    (void)visible;
    if (!functions) return NULL;
    if (fmuType != fmi2CoSimulation) {
        send_log(functions, name, fmi2Error, "logStatusError", "fmi2Instantiate: " PLANT_MODEL_IDENTIFIER " supports Co-Simulation only");
        return NULL;
    }
    if (!fi_token_matches(fmuGUID, "fmi2Instantiate", "GUID", text, sizeof text)) {
        send_log(functions, name, fmi2Error, "logStatusError", text);
        return NULL;
    }
    c = (Instance *)allocate(functions, sizeof *c);
    if (!c) return NULL;
    memset(c, 0, sizeof *c);
    c->cb = *functions;
    if (fi_init(&c->fi, &FMI2_API, "fmi2Instantiate", name, loggingOn != fmi2False) != FI_OK) {
        release(functions, c);
        return NULL;
    }
#ifdef FI_MODEL_RESOURCES /* a model with resources reads them now: a bad one fails instantiation */
    if (FI_MODEL_RESOURCES(&c->fi, "fmi2Instantiate", fmuResourceLocation) != FI_OK) {
        fi_free_instance(&c->fi);
        return NULL;
    }
#endif
    return c;
}

void fmi2FreeInstance(fmi2Component c) { fi_free_instance(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; /* fixed-step RK4: no tolerance */
    (void)stopTimeDefined; (void)stopTime;
    return S(fi_setup_experiment(c, "fmi2SetupExperiment", startTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return S(fi_enter_initialization(c, "fmi2EnterInitializationMode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return S(fi_exit_initialization(c, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c) { return S(fi_terminate(c, "fmi2Terminate")); }

fmi2Status fmi2Reset(fmi2Component c) { return S(fi_reset(c, "fmi2Reset")); }

/* ------------------------------------------------------------------ get and set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return S(fi_get_real(c, "fmi2GetReal", vr, nvr, value, nvr));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return S(fi_get_integer(c, "fmi2GetInteger", vr, nvr, value, nvr));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return S(fi_get_boolean(c, "fmi2GetBoolean", vr, nvr, value, nvr));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    return S(fi_no_variables(c, "fmi2GetString", FI_GET, "String", vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return S(fi_set_real(c, "fmi2SetReal", vr, nvr, value, nvr));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return S(fi_set_integer(c, "fmi2SetInteger", vr, nvr, value, nvr));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return S(fi_set_boolean(c, "fmi2SetBoolean", vr, nvr, value, nvr));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    return S(fi_no_variables(c, "fmi2SetString", FI_SET, "String", vr, nvr, value));
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return S(fi_get_state(c, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    return S(fi_set_state(c, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return S(fi_free_state(c, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    return S(fi_serialized_size(c, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    return S(fi_serialize(c, "fmi2SerializeFMUstate", FMUstate, serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    return S(fi_deserialize(c, "fmi2DeSerializeFMUstate", serializedState, size, FMUstate));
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

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    return S(fi_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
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

/* The status queries a master may make after a step: last successful time, terminated. */
static int status_query(fmi2Component c, const char *function, const void *value)
{
    return fi_allowed(c, function, FI_STEP | FI_TERM | FI_ERR) && fi_not_null(c, function, "value", value);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (!status_query(c, "fmi2GetRealStatus", value)) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime");
    *value = plant_time(&((FiInstance *)c)->s.model);
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus", "no integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (!status_query(c, "fmi2GetBooleanStatus", value)) return fmi2Error;
    if (s != fmi2Terminated) return unsupported(c, "fmi2GetBooleanStatus", "only fmi2Terminated");
    *value = fmi2False; /* the plant never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus", "no string status");
}
