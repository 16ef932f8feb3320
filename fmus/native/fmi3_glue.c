/* FMI 3.0 glue of the compiled flexcosim FMUs: the FMI 3.0 functions over the shared glue.

   The same models (plant.c, controller.c, reference.c) and the same shared glue
   (glue_common.c: variables, parameter checks, the step, states, misuse answers) as the FMI
   2.0 FMUs; this file is the FMI 3.0 form of it (docs/hosting.md, "FMI 3.0"):
   - Co-Simulation for every model, Model Exchange for the models with continuous states (the
     plant), one binary and one modelIdentifier;
   - Real variables are Float64, Integer ones Int32, Boolean ones Boolean and Enumeration ones
     Enumeration (read and written with fmi3Get/SetInt64, as FMI 3.0 says); every variable is
     a scalar, so nValues must equal nValueReferences;
   - the independent variable `time` (value reference N_VARIABLES, FMI 3.0 requires one) reads
     the instance's time;
   - no event mode in co-simulation, no early return and no intermediate update: a doStep has
     no event inside it to stop at (no event indicator, no clock), and the values between
     communication points are RK4 stages, not solution points (docs/hosting.md, "FMI 3.0");
     fmi3InstantiateCoSimulation refuses eventModeUsed, and ignores earlyReturnAllowed (an FMU
     may always complete the step);
   - the types, functions and modes FMI 3.0 adds and these FMUs have no use for (Float32,
     the other integer widths, String, Binary, clocks, configuration mode, scheduled execution,
     derivatives) answer fmi3Error with one line, or NULL for an instantiation. */
#include <stdbool.h>

#include "fmi3Functions.h"

typedef fmi3LogMessageCallback GlueLogger;

/* One error line to an FMI 3.0 logger (the message is text, not a format). */
static void host_log(GlueLogger logger, void *environment, const char *instance_name,
                     const char *line) {
    (void)instance_name;
    logger(environment, fmi3Error, "logStatusError", line);
}

#define NAME_SET_STATE "fmi3SetFMUState"
#define NAME_FREE_STATE "fmi3FreeFMUState"
#define NAME_RESET "fmi3Reset"
#define NAME_TERMINATE "fmi3Terminate"
#define NAME_SERIALIZED_SIZE "fmi3SerializedFMUStateSize"
#define GLUE_ME_CHECKS /* the ME functions exist in every FMI 3.0 FMU (refusing CS instances) */
#define FLEXCOSIM_GLUE
#include "glue_common.c"

#define VR_INDEPENDENT_TIME ((fmi3ValueReference)N_VARIABLES)

/* ---- FMI functions: instance ------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    LIVE_INSTANCE(inst, c, "fmi3SetDebugLogging");
    glue_set_debug_logging(inst, loggingOn, nCategories, categories);
    return fmi3OK;
}

/* The instance, or NULL after one line if the token does not match (or no memory). */
static fmi3Instance instantiate(fmi3String instanceName, fmi3String instantiationToken,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                                fmi3LogMessageCallback logMessage, const char *problem,
                                int model_exchange) {
    const char *name = instanceName ? instanceName : "";
    if (!problem && instantiationToken && strcmp(instantiationToken, MODEL_GUID) != 0)
        problem = "the instantiationToken does not match this FMU's modelDescription.xml";
    if (problem) {
        refuse_instantiation(logMessage, environment, name, loggingOn, problem);
        return NULL;
    }
    return glue_instantiate(name, logMessage, environment, loggingOn, model_exchange);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; /* not used: the start values are compiled in (any path runs) */
    (void)visible;
#ifdef MODEL_EXCHANGE
    const char *problem = NULL;
#else
    const char *problem = "fmi3InstantiateModelExchange: this FMU has no Model Exchange interface";
#endif
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage, problem, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* allowed, never used: every doStep completes */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* providesIntermediateUpdate is false: never called */
    const char *problem = NULL;
    if (eventModeUsed)
        problem = "fmi3InstantiateCoSimulation: eventModeUsed, but hasEventMode is false";
    else if (nRequiredIntermediateVariables)
        problem = "fmi3InstantiateCoSimulation: intermediate variables required, but "
                  "providesIntermediateUpdate is false";
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage, problem, 0);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)resourcePath;
    (void)visible;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage, "fmi3InstantiateScheduledExecution: this FMU has no Scheduled "
                       "Execution interface", 0);
}

void fmi3FreeInstance(fmi3Instance c) { glue_free_instance(c, "fmi3FreeInstance"); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    LIVE_INSTANCE(inst, c, "fmi3EnterInitializationMode");
    int status = glue_enter_initialization(inst, "fmi3EnterInitializationMode");
    if (status == fmi3OK)
        inst->saved.values.time = startTime;
    return status;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    LIVE_INSTANCE(inst, c, "fmi3ExitInitializationMode");
    return glue_exit_initialization(inst, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    LIVE_INSTANCE(inst, c, "fmi3EnterEventMode");
    return inst->model_exchange ? check_me(inst, "fmi3EnterEventMode", 1)
                                : fail(inst, "fmi3EnterEventMode: hasEventMode is false");
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    LIVE_INSTANCE(inst, c, "fmi3Terminate");
    return glue_terminate(inst);
}

fmi3Status fmi3Reset(fmi3Instance c) {
    LIVE_INSTANCE(inst, c, "fmi3Reset");
    return glue_reset(inst);
}

/* ---- FMI functions: getting and setting values ------------------------------------------ */

/* Every variable is a scalar: one value per value reference. */
static int check_counts(Instance *inst, const char *call, size_t nvr, size_t n_values) {
    if (nvr == n_values)
        return fmi3OK;
    return failf(inst, "%s: %u values for %u value references (every variable is a scalar)",
                 call, (unsigned)n_values, (unsigned)nvr);
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3GetFloat64");
    int status = check_counts(inst, "fmi3GetFloat64", nvr, nValues);
    if (status == fmi3OK)
        status = check_arrays(inst, "fmi3GetFloat64", nvr, vr, values);
    if (status == fmi3OK)
        status = refresh_if_needed(inst, vr, nvr);
    for (size_t i = 0; i < nvr && status == fmi3OK; i++) {
        if (vr[i] == VR_INDEPENDENT_TIME) {
            values[i] = inst->saved.values.time;
            continue;
        }
        status = check_reference(inst, vr[i], MASK_REAL, "Float64");
        if (status == fmi3OK)
            values[i] = inst->saved.values.real[vr[i]];
    }
    return status;
}

/* The Int32, Boolean or Enumeration (Int64) values, checked first, through integer[]. */
static int get_integers(Instance *inst, const char *call, const fmi3ValueReference vr[],
                        size_t nvr, size_t n_values, int mask, const char *type_name,
                        void *values, size_t width) {
    int status = check_counts(inst, call, nvr, n_values);
    if (status == fmi3OK)
        status = check_arrays(inst, call, nvr, vr, values);
    for (size_t i = 0; i < nvr && status == fmi3OK; i++) {
        status = check_reference(inst, vr[i], mask, type_name);
        if (status != fmi3OK)
            break;
        int x = inst->saved.values.integer[vr[i]];
        if (width == sizeof(fmi3Int64))
            ((fmi3Int64 *)values)[i] = x;
        else if (width == sizeof(fmi3Int32))
            ((fmi3Int32 *)values)[i] = x;
        else
            ((fmi3Boolean *)values)[i] = x != 0;
    }
    return status;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3GetInt32");
    return get_integers(inst, "fmi3GetInt32", vr, nvr, nValues, MASK_INTEGER, "Int32", values,
                        sizeof *values);
}

fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int64 values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3GetInt64");
    return get_integers(inst, "fmi3GetInt64", vr, nvr, nValues, MASK_ENUMERATION,
                        "Enumeration (Int64)", values, sizeof *values);
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3GetBoolean");
    return get_integers(inst, "fmi3GetBoolean", vr, nvr, nValues, MASK_BOOLEAN, "Boolean",
                        values, sizeof *values);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3SetFloat64");
    int status = check_counts(inst, "fmi3SetFloat64", nvr, nValues);
    return status == fmi3OK ? set_reals(inst, "fmi3SetFloat64", vr, nvr, values, "Float64") : status;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3SetInt32");
    int status = check_counts(inst, "fmi3SetInt32", nvr, nValues);
    if (status == fmi3OK)
        status = check_arrays(inst, "fmi3SetInt32", nvr, vr, values);
    if (status == fmi3OK)
        status = check_all_settable(inst, vr, nvr, MASK_INTEGER, "Int32");
    if (status != fmi3OK)
        return status;
    for (size_t i = 0; i < nvr; i++)
        inst->saved.values.integer[vr[i]] = values[i];
    inst->saved.outputs_stale = 1;
    return fmi3OK;
}

fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int64 values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3SetInt64");
    int status = check_counts(inst, "fmi3SetInt64", nvr, nValues);
    if (status == fmi3OK)
        status = check_arrays(inst, "fmi3SetInt64", nvr, vr, values);
    if (status == fmi3OK)
        status = check_all_settable(inst, vr, nvr, MASK_ENUMERATION, "Enumeration (Int64)");
    for (size_t i = 0; i < nvr && status == fmi3OK; i++)
        if (values[i] < INT32_MIN || values[i] > INT32_MAX)
            status = failf(inst, "fmi3SetInt64: %s = %lld is not an item of its enumeration",
                           VARIABLES[vr[i]].name, (long long)values[i]);
    if (status != fmi3OK)
        return status;
    for (size_t i = 0; i < nvr; i++)
        inst->saved.values.integer[vr[i]] = (int)values[i];
    inst->saved.outputs_stale = 1;
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    LIVE_INSTANCE(inst, c, "fmi3SetBoolean");
    int status = check_counts(inst, "fmi3SetBoolean", nvr, nValues);
    if (status == fmi3OK)
        status = check_arrays(inst, "fmi3SetBoolean", nvr, vr, values);
    if (status == fmi3OK)
        status = check_all_settable(inst, vr, nvr, MASK_BOOLEAN, "Boolean");
    if (status != fmi3OK)
        return status;
    for (size_t i = 0; i < nvr; i++)
        inst->saved.values.integer[vr[i]] = values[i] ? 1 : 0;
    inst->saved.outputs_stale = 1;
    return fmi3OK;
}

/* The types these FMUs have no variable of: any value reference is refused. */
#define NO_VARIABLES_OF_TYPE(function, type_name, ...)                                         \
    fmi3Status function(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, __VA_ARGS__) { \
        LIVE_INSTANCE(inst, c, #function);                                                      \
        CHECK_ARRAYS(inst, #function, nvr, vr, vr);                                            \
        return nvr ? failf(inst, "Variable with valueReference=%u is not of type " type_name "!", \
                           (unsigned)vr[0]) : fmi3OK;                                          \
    }

#define UNUSED_VALUES(function, type_name, type)                                              \
    NO_VARIABLES_OF_TYPE(function, type_name, type values[], size_t nValues)

static fmi3Status unsupported(fmi3Instance c, const char *call, const char *why) {
    LIVE_INSTANCE(inst, c, call);
    return failf(inst, "%s: %s", call, why);
}

#define UNSUPPORTED(function, why, ...)                                                        \
    fmi3Status function(fmi3Instance c, __VA_ARGS__) { return unsupported(c, #function, why); }

#define UNSUPPORTED0(function, why)                                                            \
    fmi3Status function(fmi3Instance c) { return unsupported(c, #function, why); }

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
UNUSED_VALUES(fmi3GetFloat32, "Float32", fmi3Float32)
UNUSED_VALUES(fmi3GetInt8, "Int8", fmi3Int8)
UNUSED_VALUES(fmi3GetUInt8, "UInt8", fmi3UInt8)
UNUSED_VALUES(fmi3GetInt16, "Int16", fmi3Int16)
UNUSED_VALUES(fmi3GetUInt16, "UInt16", fmi3UInt16)
UNUSED_VALUES(fmi3GetUInt32, "UInt32", fmi3UInt32)
UNUSED_VALUES(fmi3GetUInt64, "UInt64", fmi3UInt64)
UNUSED_VALUES(fmi3GetString, "String", fmi3String)
UNUSED_VALUES(fmi3SetFloat32, "Float32", const fmi3Float32)
UNUSED_VALUES(fmi3SetInt8, "Int8", const fmi3Int8)
UNUSED_VALUES(fmi3SetUInt8, "UInt8", const fmi3UInt8)
UNUSED_VALUES(fmi3SetInt16, "Int16", const fmi3Int16)
UNUSED_VALUES(fmi3SetUInt16, "UInt16", const fmi3UInt16)
UNUSED_VALUES(fmi3SetUInt32, "UInt32", const fmi3UInt32)
UNUSED_VALUES(fmi3SetUInt64, "UInt64", const fmi3UInt64)
UNUSED_VALUES(fmi3SetString, "String", const fmi3String)
NO_VARIABLES_OF_TYPE(fmi3GetBinary, "Binary", size_t valueSizes[], fmi3Binary values[],
                     size_t nValues)
NO_VARIABLES_OF_TYPE(fmi3SetBinary, "Binary", const size_t valueSizes[],
                     const fmi3Binary values[], size_t nValues)
NO_VARIABLES_OF_TYPE(fmi3GetClock, "Clock", fmi3Clock values[])
NO_VARIABLES_OF_TYPE(fmi3SetClock, "Clock", const fmi3Clock values[])
NO_VARIABLES_OF_TYPE(fmi3GetIntervalDecimal, "Clock", fmi3Float64 intervals[],
                     fmi3IntervalQualifier qualifiers[])
NO_VARIABLES_OF_TYPE(fmi3GetIntervalFraction, "Clock", fmi3UInt64 counters[],
                     fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_VARIABLES_OF_TYPE(fmi3GetShiftDecimal, "Clock", fmi3Float64 shifts[])
NO_VARIABLES_OF_TYPE(fmi3GetShiftFraction, "Clock", fmi3UInt64 counters[],
                     fmi3UInt64 resolutions[])
NO_VARIABLES_OF_TYPE(fmi3SetIntervalDecimal, "Clock", const fmi3Float64 intervals[])
NO_VARIABLES_OF_TYPE(fmi3SetIntervalFraction, "Clock", const fmi3UInt64 counters[],
                     const fmi3UInt64 resolutions[])
NO_VARIABLES_OF_TYPE(fmi3SetShiftDecimal, "Clock", const fmi3Float64 shifts[])
NO_VARIABLES_OF_TYPE(fmi3SetShiftFraction, "Clock", const fmi3UInt64 counters[],
                     const fmi3UInt64 resolutions[])

UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "the dependencies are in modelDescription.xml "
            "only", fmi3ValueReference valueReference, size_t *nDependencies)
UNSUPPORTED(fmi3GetVariableDependencies, "the dependencies are in modelDescription.xml only",
            fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
            fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
            fmi3DependencyKind dependencyKinds[], size_t nDependencies)
UNSUPPORTED(fmi3GetDirectionalDerivative, "providesDirectionalDerivatives is false",
            const fmi3ValueReference unknowns[], size_t nUnknowns,
            const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
            size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
UNSUPPORTED(fmi3GetAdjointDerivative, "providesAdjointDerivatives is false",
            const fmi3ValueReference unknowns[], size_t nUnknowns,
            const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
            size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
UNSUPPORTED(fmi3GetOutputDerivatives, "maxOutputDerivativeOrder is 0",
            const fmi3ValueReference valueReferences[], size_t nValueReferences,
            const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
UNSUPPORTED(fmi3ActivateModelPartition, "this FMU has no Scheduled Execution interface",
            fmi3ValueReference clockReference, fmi3Float64 activationTime)
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
UNSUPPORTED0(fmi3EnterConfigurationMode, "the FMU has no structural parameters")
UNSUPPORTED0(fmi3ExitConfigurationMode, "the FMU has no structural parameters")
UNSUPPORTED0(fmi3EvaluateDiscreteStates, "the FMU has no clocks")
UNSUPPORTED0(fmi3EnterStepMode, "hasEventMode is false: the instance is in step mode after "
             "fmi3ExitInitializationMode")

/* ---- FMI functions: the step ------------------------------------------------------------ */

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    LIVE_INSTANCE(inst, c, "fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(inst, "fmi3DoStep: no place for the answers given (NULL)");
    int status = glue_do_step(inst, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = inst->saved.values.time;
    return status;
}

/* ---- FMI functions: FMU state ----------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    LIVE_INSTANCE(inst, c, "fmi3GetFMUState");
    return glue_get_state(inst, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    LIVE_INSTANCE(inst, c, "fmi3SetFMUState");
    return glue_set_state(inst, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    LIVE_INSTANCE(inst, c, "fmi3FreeFMUState");
    return glue_free_state(inst, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    LIVE_INSTANCE(inst, c, "fmi3SerializedFMUStateSize");
    return glue_serialized_size(inst, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    LIVE_INSTANCE(inst, c, "fmi3SerializeFMUState");
    return glue_serialize(inst, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    LIVE_INSTANCE(inst, c, "fmi3DeserializeFMUState");
    return glue_deserialize(inst, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

/* ---- FMI functions: Model Exchange (the plant; a co-simulation instance is refused) ------ */

#ifdef MODEL_EXCHANGE
#define ME_CALL(call, expression) (expression)
#else
#define ME_CALL(call, expression) check_me(inst, call, 0)
#endif

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    LIVE_INSTANCE(inst, c, "fmi3UpdateDiscreteStates");
    int status = check_me(inst, "fmi3UpdateDiscreteStates", 1);
    if (status != fmi3OK)
        return status;
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged
        || !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return fail(inst, "fmi3UpdateDiscreteStates: no place for the answers given (NULL)");
    *discreteStatesNeedUpdate = false;
    *terminateSimulation = false;
    *nominalsOfContinuousStatesChanged = false;
    *valuesOfContinuousStatesChanged = false;
    *nextEventTimeDefined = false;
    *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    LIVE_INSTANCE(inst, c, "fmi3EnterContinuousTimeMode");
    return check_me(inst, "fmi3EnterContinuousTimeMode", 1);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    LIVE_INSTANCE(inst, c, "fmi3CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    int status = check_me(inst, "fmi3CompletedIntegratorStep", 1);
    if (status != fmi3OK)
        return status;
    if (!enterEventMode || !terminateSimulation)
        return fail(inst, "fmi3CompletedIntegratorStep: no place for the answers given (NULL)");
    *enterEventMode = false;
    *terminateSimulation = false;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    LIVE_INSTANCE(inst, c, "fmi3SetTime");
    (void)time;
    return ME_CALL("fmi3SetTime", me_set_time(inst, "fmi3SetTime", time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi3SetContinuousStates");
    (void)x;
    (void)nx;
    return ME_CALL("fmi3SetContinuousStates", me_set_states(inst, "fmi3SetContinuousStates", x, nx));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi3GetContinuousStateDerivatives");
    (void)derivatives;
    (void)nx;
    return ME_CALL("fmi3GetContinuousStateDerivatives",
                   me_get_computed(inst, "fmi3GetContinuousStateDerivatives", DERIVATIVE_VRS,
                                   derivatives, nx));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    LIVE_INSTANCE(inst, c, "fmi3GetEventIndicators");
    (void)eventIndicators;
    return me_no_event_indicators(inst, "fmi3GetEventIndicators", ni);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi3GetContinuousStates");
    (void)x;
    (void)nx;
    return ME_CALL("fmi3GetContinuousStates",
                   me_get_computed(inst, "fmi3GetContinuousStates", STATE_VRS, x, nx));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi3GetNominalsOfContinuousStates");
    (void)nominals;
    (void)nx;
    return ME_CALL("fmi3GetNominalsOfContinuousStates",
                   me_nominals(inst, "fmi3GetNominalsOfContinuousStates", nominals, nx));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators) {
    LIVE_INSTANCE(inst, c, "fmi3GetNumberOfEventIndicators");
    if (!nEventIndicators)
        return fail(inst, "fmi3GetNumberOfEventIndicators: no place for the number given (NULL)");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates) {
    LIVE_INSTANCE(inst, c, "fmi3GetNumberOfContinuousStates");
    if (!nContinuousStates)
        return fail(inst, "fmi3GetNumberOfContinuousStates: no place for the number given (NULL)");
#ifdef MODEL_EXCHANGE
    *nContinuousStates = N_CONTINUOUS_STATES;
#else
    *nContinuousStates = 0;
#endif
    return fmi3OK;
}
