/* FMI 2.0 glue of the compiled flexcosim FMUs: the FMI 2.0 functions over the shared glue.

   What the FMUs do (variables, parameter checks, the step, states, misuse answers) is
   glue_common.c, shared with the FMI 3.0 glue (fmi3_glue.c); this file is the FMI 2.0 form
   of it: the fmi2 calls, their types, and the logger. The message is passed as the logger's
   format, with '%' doubled and no arguments, so that a host that formats and one that does
   not show the same line (docs/hosting.md). Model Exchange (the plant) is
   fmi2_model_exchange.c, included at the end. */
#include "fmi2Functions.h"

typedef fmi2CallbackLogger GlueLogger;

/* One error line to an FMI 2.0 logger: the line is its own format, '%' doubled. */
static void host_log(GlueLogger logger, void *environment, const char *instance_name,
                     const char *line) {
    char format[8900];
    size_t n = 0;
    for (const char *p = line; *p && n + 2 < sizeof format; p++) {
        if (*p == '%')
            format[n++] = '%';
        format[n++] = *p;
    }
    format[n] = '\0';
    logger(environment, instance_name, fmi2Error, "logStatusError", format);
}

#define NAME_SET_STATE "fmi2SetFMUstate"
#define NAME_FREE_STATE "fmi2FreeFMUstate"
#define NAME_RESET "fmi2Reset"
#define NAME_TERMINATE "fmi2Terminate"
#define NAME_SERIALIZED_SIZE "fmi2SerializedFMUstateSize"
#define FLEXCOSIM_GLUE
#include "glue_common.c"

/* FMI 2.0 reads and writes Boolean and Enumeration variables with the Integer functions. */
#define MASK_FMI2_INTEGER (MASK_INTEGER | MASK_BOOLEAN | MASK_ENUMERATION)

/* ---- FMI functions: instance ------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)visible;
    (void)fmuResourceLocation; /* not used: the start values are compiled in (any URI runs) */
    const char *name = instanceName ? instanceName : "";
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    void *environment = functions ? functions->componentEnvironment : NULL;
    const char *problem = NULL;
#ifdef MODEL_EXCHANGE
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange)
        problem = "fmi2Instantiate: the fmuType is neither co-simulation nor model exchange";
#else
    if (fmuType != fmi2CoSimulation)
        problem = "fmi2Instantiate: only co-simulation is supported";
#endif
    else if (fmuGUID && strcmp(fmuGUID, MODEL_GUID) != 0)
        problem = "fmi2Instantiate: the GUID does not match this FMU's modelDescription.xml";
    if (problem) {
        refuse_instantiation(logger, environment, name, loggingOn, problem);
        return NULL;
    }
    return glue_instantiate(name, logger, environment, loggingOn, fmuType == fmi2ModelExchange);
}

void fmi2FreeInstance(fmi2Component c) { glue_free_instance(c, "fmi2FreeInstance"); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetDebugLogging");
    glue_set_debug_logging(inst, loggingOn, nCategories, categories);
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    LIVE_INSTANCE(inst, c, "fmi2SetupExperiment");
    if (inst->phase != PHASE_INSTANTIATED)
        return fail(inst, "fmi2SetupExperiment called after initialisation started");
    inst->saved.values.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2EnterInitializationMode");
    return glue_enter_initialization(inst, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2ExitInitializationMode");
    return glue_exit_initialization(inst, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2Terminate");
    return glue_terminate(inst);
}

fmi2Status fmi2Reset(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2Reset");
    return glue_reset(inst);
}

/* ---- FMI functions: getting and setting values ------------------------------------------ */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetReal");
    CHECK_ARRAYS(inst, "fmi2GetReal", nvr, vr, value);
    int status = refresh_if_needed(inst, vr, nvr);
    for (size_t i = 0; i < nvr && status == fmi2OK; i++) {
        status = check_reference(inst, vr[i], MASK_REAL, "Real");
        if (status == fmi2OK)
            value[i] = inst->saved.values.real[vr[i]];
    }
    return status;
}

static fmi2Status get_integers(Instance *inst, const char *call, const fmi2ValueReference vr[],
                               size_t nvr, int value[]) {
    CHECK_ARRAYS(inst, call, nvr, vr, value);
    for (size_t i = 0; i < nvr; i++) {
        int status = check_reference(inst, vr[i], MASK_FMI2_INTEGER, "Integer");
        if (status != fmi2OK)
            return status;
        value[i] = inst->saved.values.integer[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetInteger");
    return get_integers(inst, "fmi2GetInteger", vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetBoolean");
    return get_integers(inst, "fmi2GetBoolean", vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetString");
    CHECK_ARRAYS(inst, "fmi2GetString", nvr, vr, value);
    return nvr ? failf(inst, "Variable with valueReference=%u is not of type String!",
                       (unsigned)vr[0]) : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetReal");
    return set_reals(inst, "fmi2SetReal", vr, nvr, value, "Real");
}

static fmi2Status set_integers(Instance *inst, const char *call, const fmi2ValueReference vr[],
                               size_t nvr, const int value[], int boolean) {
    CHECK_ARRAYS(inst, call, nvr, vr, value);
    int status = check_all_settable(inst, vr, nvr, MASK_FMI2_INTEGER, "Integer");
    if (status != fmi2OK)
        return status;
    for (size_t i = 0; i < nvr; i++)
        inst->saved.values.integer[vr[i]] = boolean ? value[i] != 0 : value[i];
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetInteger");
    return set_integers(inst, "fmi2SetInteger", vr, nvr, value, 0);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetBoolean");
    return set_integers(inst, "fmi2SetBoolean", vr, nvr, value, 1);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetString");
    CHECK_ARRAYS(inst, "fmi2SetString", nvr, vr, value);
    return nvr ? failf(inst, "Variable with valueReference=%u is not of type String!",
                       (unsigned)vr[0]) : fmi2OK;
}

/* ---- FMI functions: the step ------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    LIVE_INSTANCE(inst, c, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return glue_do_step(inst, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2CancelStep");
    return fail(inst, "fmi2CancelStep: doStep never returns fmi2Pending");
}

/* Input derivatives (docs/cosimulation.md#input-derivatives): the n-th time derivative of a
   continuous Real input at the communication point, used by the next doStep (the model
   integrates the input as its Taylor polynomial across the step, and the input ends the step
   at the polynomial's value); setting an input's value clears that input's derivatives. All
   or nothing, as the setters. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetRealInputDerivatives");
    char text[32];
    Values *v = &inst->saved.values;
    if (!CAN_INTERPOLATE_INPUTS)
        return fail(inst, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
    if (inst->phase != PHASE_INITIALIZATION && inst->phase != PHASE_STEP)
        return fail(inst, "fmi2SetRealInputDerivatives called outside initialisation and steps");
    CHECK_ARRAYS(inst, "fmi2SetRealInputDerivatives", nvr, vr, order);
    CHECK_ARRAYS(inst, "fmi2SetRealInputDerivatives", nvr, value, value);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].type != TYPE_REAL
            || VARIABLES[vr[i]].causality != CAUSALITY_INPUT)
            return failf(inst, "fmi2SetRealInputDerivatives: valueReference=%u is not a Real input",
                         (unsigned)vr[i]);
        if (order[i] < 1 || order[i] > MAX_INPUT_DERIVATIVE_ORDER)
            return failf(inst, "fmi2SetRealInputDerivatives: order %d of %s: allowed 1 to %d",
                         (int)order[i], VARIABLES[vr[i]].name, MAX_INPUT_DERIVATIVE_ORDER);
        if (value[i] - value[i] != 0.0)
            return failf(inst, "fmi2SetRealInputDerivatives: derivative %d of %s = %s is not finite",
                         (int)order[i], VARIABLES[vr[i]].name, python_repr(value[i], text));
    }
    for (size_t i = 0; i < nvr; i++) {
        v->input_derivative[order[i] - 1][vr[i]] = value[i];
        v->input_derivatives_set = 1;
    }
    return fmi2OK;
}

/* The derivatives of outputs the model knows (model_output_derivative), at the current point. */
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetRealOutputDerivatives");
    if (MAX_OUTPUT_DERIVATIVE_ORDER < 1)
        return fail(inst, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
    if (inst->phase != PHASE_INITIALIZATION && inst->phase != PHASE_STEP)
        return fail(inst, "fmi2GetRealOutputDerivatives called outside initialisation and steps");
    CHECK_ARRAYS(inst, "fmi2GetRealOutputDerivatives", nvr, vr, order);
    CHECK_ARRAYS(inst, "fmi2GetRealOutputDerivatives", nvr, value, value);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].type != TYPE_REAL
            || VARIABLES[vr[i]].causality != CAUSALITY_OUTPUT)
            return failf(inst, "fmi2GetRealOutputDerivatives: valueReference=%u is not a Real output",
                         (unsigned)vr[i]);
        if (order[i] < 1 || order[i] > MAX_OUTPUT_DERIVATIVE_ORDER)
            return failf(inst, "fmi2GetRealOutputDerivatives: order %d of %s: allowed 1 to %d",
                         (int)order[i], VARIABLES[vr[i]].name, MAX_OUTPUT_DERIVATIVE_ORDER);
    }
    if (inst->saved.outputs_stale) {
        fmi2Status status = refresh_outputs(inst);
        if (status != fmi2OK)
            return status;
    }
    for (size_t i = 0; i < nvr; i++) {
        Message error = {{0}, 0};
        if (model_output_derivative(&inst->saved.values, inst->model, (int)vr[i], (int)order[i],
                                    &value[i], &error) != 0)
            return failf(inst, "fmi2GetRealOutputDerivatives: derivative %d of %s is not known (%s)",
                         (int)order[i], VARIABLES[vr[i]].name, error.text);
    }
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetDirectionalDerivative");
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail(inst, "fmi2GetDirectionalDerivative: providesDirectionalDerivative is false");
}

static fmi2Status no_status(Instance *inst, const char *what) {
    return failf(inst, "%s: doStep is synchronous, there is no asynchronous status", what);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    LIVE_INSTANCE(inst, c, "fmi2GetStatus");
    (void)s;
    (void)value;
    return no_status(inst, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    LIVE_INSTANCE(inst, c, "fmi2GetRealStatus");
    CHECK_ARRAYS(inst, "fmi2GetRealStatus", 1, value, value);
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->saved.values.time;
        return fmi2OK;
    }
    return no_status(inst, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    LIVE_INSTANCE(inst, c, "fmi2GetIntegerStatus");
    (void)s;
    (void)value;
    return no_status(inst, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    LIVE_INSTANCE(inst, c, "fmi2GetBooleanStatus");
    CHECK_ARRAYS(inst, "fmi2GetBooleanStatus", 1, value, value);
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return no_status(inst, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    LIVE_INSTANCE(inst, c, "fmi2GetStringStatus");
    (void)s;
    (void)value;
    return no_status(inst, "fmi2GetStringStatus");
}

/* ---- FMI functions: FMU state ----------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2GetFMUstate");
    return glue_get_state(inst, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2SetFMUstate");
    return glue_set_state(inst, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2FreeFMUstate");
    return glue_free_state(inst, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    LIVE_INSTANCE(inst, c, "fmi2SerializedFMUstateSize");
    return glue_serialized_size(inst, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    LIVE_INSTANCE(inst, c, "fmi2SerializeFMUstate");
    return glue_serialize(inst, "fmi2SerializeFMUstate", FMUstate,
                          (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2DeSerializeFMUstate");
    return glue_deserialize(inst, "fmi2DeSerializeFMUstate",
                            (const unsigned char *)serializedState, size, FMUstate);
}

#ifdef MODEL_EXCHANGE
/* The Model Exchange functions use the instance and the checks above: one translation unit. */
#define FLEXCOSIM_FMI2_GLUE
#include "fmi2_model_exchange.c"
#endif
