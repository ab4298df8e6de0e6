/*
 * FMI 3.0 Co-Simulation API of the plant: each exported function maps its arguments onto the
 * shared instance layer (fmi_instance.c: modes, checks, logging, FMU state) over the model
 * (plant_model.c). What is FMI 3's own lives here: the log callback, the instantiation checks,
 * doStep's output flags and the names in messages (Real = Float64, Integer = Int32). Every
 * function of fmi3Functions.h is exported (unprefixed); those this FMU does not support log
 * and return fmi3Error.
 */
#include <stdlib.h>

#include "fmi3Functions.h"
#include "fmi_instance.h"

/* fmi3Status and FiStatus share their values; the value reference types are the same. */
typedef char status_values_match[(fmi3OK == (int)FI_OK && fmi3Warning == (int)FI_WARNING
                                  && fmi3Discard == (int)FI_DISCARD && fmi3Error == (int)FI_ERROR
                                  && fmi3Fatal == (int)FI_FATAL) ? 1 : -1];
#define S(status) ((fmi3Status)(status))

typedef struct {
    FiInstance fi; /* first: an Instance * is an FiInstance * */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Instance;

/* ------------------------------------------------------------------ callbacks */

static void api_log(const FiInstance *c, FiStatus status, const char *category, const char *text)
{
    const Instance *instance = (const Instance *)(const void *)c;
    if (instance->log_message) instance->log_message(instance->environment, S(status), category, text);
}

static void *api_allocate(const FiInstance *c, size_t size)
{
    (void)c;
    return calloc(1, size);
}

static void api_release(const FiInstance *c, void *p)
{
    (void)c;
    free(p);
}

static const FiApi FMI3_API = {
    .step_mode_name = "StepMode",
    .real_type = "Float64",
    .integer_type = "Int32",
    .exit_initialization = "fmi3ExitInitializationMode",
    .vr_argument = "valueReferences",
    .values_argument = "values",
    .state_argument = "FMUState",
    .c99_boolean = 1,
    .log = api_log,
    .allocate = api_allocate,
    .release = api_release,
};

static fmi3Status unsupported(fmi3Instance c, const char *function, const char *why)
{
    return S(fi_unsupported(c, function, why));
}

/* ------------------------------------------------------------------ common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    return S(fi_set_debug_logging(instance, "fmi3SetDebugLogging", loggingOn, nCategories, categories));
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
           "fmi3InstantiateModelExchange: " PLANT_MODEL_IDENTIFIER " supports Co-Simulation only");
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
           "fmi3InstantiateScheduledExecution: " PLANT_MODEL_IDENTIFIER " supports Co-Simulation only");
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
#ifndef FI_MODEL_RESOURCES
    (void)resourcePath; /* the plant has no resources */
#endif
    (void)visible; (void)earlyReturnAllowed; /* never returns early */
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!fi_token_matches(instantiationToken, "fmi3InstantiateCoSimulation", "instantiationToken", text, sizeof text)) {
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
    c->environment = instanceEnvironment;
    c->log_message = logMessage;
    if (fi_init(&c->fi, &FMI3_API, "fmi3InstantiateCoSimulation", name, loggingOn) != FI_OK) {
        free(c);
        return NULL;
    }
#ifdef FI_MODEL_RESOURCES /* a model with resources reads them now: a bad one fails instantiation */
    if (FI_MODEL_RESOURCES(&c->fi, "fmi3InstantiateCoSimulation", resourcePath) != FI_OK) {
        fi_free_instance(&c->fi);
        return NULL;
    }
#endif
    return c;
}

void fmi3FreeInstance(fmi3Instance instance) { fi_free_instance(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; /* fixed-step RK4: no tolerance */
    (void)stopTimeDefined; (void)stopTime;
    if (fi_setup_experiment(instance, "fmi3EnterInitializationMode", startTime) != FI_OK) return fmi3Error;
    return S(fi_enter_initialization(instance, "fmi3EnterInitializationMode"));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return S(fi_exit_initialization(instance, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { return unsupported(c, "fmi3EnterEventMode", "hasEventMode=false"); }

fmi3Status fmi3Terminate(fmi3Instance instance) { return S(fi_terminate(instance, "fmi3Terminate")); }

fmi3Status fmi3Reset(fmi3Instance instance) { return S(fi_reset(instance, "fmi3Reset")); }

/* ------------------------------------------------------------------ get and set */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    return S(fi_get_real(instance, "fmi3GetFloat64", valueReferences, nValueReferences, values, nValues));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    return S(fi_get_integer(instance, "fmi3GetInt32", valueReferences, nValueReferences, values, nValues));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    return S(fi_get_boolean(instance, "fmi3GetBoolean", valueReferences, nValueReferences, values, nValues));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    return S(fi_set_real(instance, "fmi3SetFloat64", valueReferences, nValueReferences, values, nValues));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    return S(fi_set_integer(instance, "fmi3SetInt32", valueReferences, nValueReferences, values, nValues));
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    return S(fi_set_boolean(instance, "fmi3SetBoolean", valueReferences, nValueReferences, values, nValues));
}

/* Types this FMU has no variables of: an empty call is fine, anything else is an error. */
#define NO_GET(Name, Type) \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, Type values[], size_t nValues) \
    { \
        (void)nValues; \
        return S(fi_no_variables(instance, "fmi3Get" #Name, FI_GET, #Name, valueReferences, nValueReferences, values)); \
    }
#define NO_SET(Name, Type) \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const Type values[], size_t nValues) \
    { \
        (void)nValues; \
        return S(fi_no_variables(instance, "fmi3Set" #Name, FI_SET, #Name, valueReferences, nValueReferences, values)); \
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
    (void)valueSizes; (void)nValues;
    return S(fi_no_variables(instance, "fmi3GetBinary", FI_GET, "Binary", valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues)
{
    (void)valueSizes; (void)nValues;
    return S(fi_no_variables(instance, "fmi3SetBinary", FI_SET, "Binary", valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    return S(fi_no_variables(instance, "fmi3GetClock", FI_GET, "Clock", valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    return S(fi_no_variables(instance, "fmi3SetClock", FI_SET, "Clock", valueReferences, nValueReferences, values));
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
    return S(fi_get_state(instance, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    return S(fi_set_state(instance, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return S(fi_free_state(instance, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    return S(fi_serialized_size(instance, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    return S(fi_serialize(instance, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    return S(fi_deserialize(instance, "fmi3DeserializeFMUState", serializedState, size, FMUState));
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

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    static const char function[] = "fmi3DoStep";
    FiInstance *c = (FiInstance *)instance;
    FiStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!fi_not_null(c, function, "eventHandlingNeeded", eventHandlingNeeded)
        || !fi_not_null(c, function, "terminateSimulation", terminateSimulation)
        || !fi_not_null(c, function, "earlyReturn", earlyReturn)
        || !fi_not_null(c, function, "lastSuccessfulTime", lastSuccessfulTime)) return fmi3Error;
    status = fi_do_step(c, function, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = plant_time(&c->s.model);
    return S(status);
}

/* ------------------------------------------------------------------ scheduled execution (unsupported) */

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition", "Scheduled Execution is not provided");
}
