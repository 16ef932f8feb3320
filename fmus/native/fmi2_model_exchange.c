/* FMI 2.0 Model Exchange functions of the native FMUs that have continuous states (the plant).

   Included at the end of fmi2_glue.c when the generated model_config.h defines MODEL_EXCHANGE:
   they use the glue's instance, its checks and its messages. The ME instance shares the
   co-simulation one's life cycle, variables, parameter checks, FMU state and misuse answers;
   after fmi2ExitInitializationMode it is in the glue's PHASE_STEP, which stands for both event
   mode and continuous-time mode (the FMU has no discrete state and no event indicator: the
   saturation acts on the input tau, and with the input held between the host's input changes
   the right-hand side is smooth; docs/hosting.md, "Model Exchange").
   The states and derivatives are the variables model_compute_outputs writes (ME_STATE_VRS,
   ME_DERIVATIVE_VRS): the derivatives are those the co-simulation step integrates.
   Compiled on its own (a build that compiles every file of sources/) it is empty. */
#ifdef FLEXCOSIM_FMI2_GLUE

static const int STATE_VRS[N_CONTINUOUS_STATES] = {ME_STATE_VRS};
static const int DERIVATIVE_VRS[N_CONTINUOUS_STATES] = {ME_DERIVATIVE_VRS};
static const double NOMINALS[N_CONTINUOUS_STATES] = {ME_NOMINALS};

/* fmi2OK if the instance is a model exchange one and, when `started`, initialised. */
static fmi2Status check_me(Instance *inst, const char *call, int started) {
    if (!inst->model_exchange)
        return failf(inst, "%s called on a co-simulation instance", call);
    if (inst->phase == PHASE_TERMINATED)
        return failf(inst, "%s called after fmi2Terminate", call);
    if (started && inst->phase != PHASE_STEP)
        return failf(inst, "%s called before initialisation ended", call);
    return fmi2OK;
}

static fmi2Status check_size(Instance *inst, const char *call, size_t n, size_t expected) {
    if (n == expected)
        return fmi2OK;
    return failf(inst, "%s: %u values given, the FMU has %u", call, (unsigned)n,
                 (unsigned)expected);
}

/* The values of the variables vrs (states or derivatives), computed if stale. */
static fmi2Status get_computed(Instance *inst, const char *call, const int *vrs, double *out,
                               size_t n) {
    fmi2Status status = check_me(inst, call, 0);
    if (status == fmi2OK)
        status = check_size(inst, call, n, N_CONTINUOUS_STATES);
    if (status == fmi2OK && inst->phase == PHASE_INSTANTIATED)
        status = failf(inst, "%s called before initialisation started", call);
    if (status == fmi2OK && inst->saved.outputs_stale)
        status = refresh_outputs(inst);
    for (size_t i = 0; i < n && status == fmi2OK; i++)
        out[i] = inst->saved.values.real[vrs[i]];
    return status;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2EnterEventMode");
    return check_me(inst, "fmi2EnterEventMode", 1);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    LIVE_INSTANCE(inst, c, "fmi2NewDiscreteStates");
    fmi2Status status = check_me(inst, "fmi2NewDiscreteStates", 1);
    if (status != fmi2OK)
        return status;
    if (!info)
        return fail(inst, "fmi2NewDiscreteStates: no place for the event info given (NULL)");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2EnterContinuousTimeMode");
    return check_me(inst, "fmi2EnterContinuousTimeMode", 1);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    LIVE_INSTANCE(inst, c, "fmi2CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    fmi2Status status = check_me(inst, "fmi2CompletedIntegratorStep", 1);
    if (status != fmi2OK)
        return status;
    if (!enterEventMode || !terminateSimulation)
        return fail(inst, "fmi2CompletedIntegratorStep: no place for the answers given (NULL)");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    LIVE_INSTANCE(inst, c, "fmi2SetTime");
    char text[32];
    fmi2Status status = check_me(inst, "fmi2SetTime", 0);
    if (status != fmi2OK)
        return status;
    if (!isfinite(time))
        return failf(inst, "fmi2SetTime: time %s is not finite", python_repr(time, text));
    inst->saved.values.time = time;
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2SetContinuousStates");
    char a[32], b[32];
    fmi2Status status = check_me(inst, "fmi2SetContinuousStates", 1);
    if (status == fmi2OK)
        status = check_size(inst, "fmi2SetContinuousStates", nx, N_CONTINUOUS_STATES);
    if (status != fmi2OK)
        return status;
    for (size_t i = 0; i < nx; i++) /* all or nothing */
        if (!isfinite(x[i]))
            return failf(inst, "fmi2SetContinuousStates: state %s = %s is not finite at t = %s s",
                         VARIABLES[STATE_VRS[i]].name, python_repr(x[i], a),
                         python_repr(inst->saved.values.time, b));
    model_set_continuous_states(inst->model, x);
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2GetDerivatives");
    return get_computed(inst, "fmi2GetDerivatives", DERIVATIVE_VRS, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    LIVE_INSTANCE(inst, c, "fmi2GetEventIndicators");
    (void)eventIndicators;
    fmi2Status status = check_me(inst, "fmi2GetEventIndicators", 0);
    return status == fmi2OK ? check_size(inst, "fmi2GetEventIndicators", ni, 0) : status;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2GetContinuousStates");
    return get_computed(inst, "fmi2GetContinuousStates", STATE_VRS, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2GetNominalsOfContinuousStates");
    fmi2Status status = check_me(inst, "fmi2GetNominalsOfContinuousStates", 0);
    if (status == fmi2OK)
        status = check_size(inst, "fmi2GetNominalsOfContinuousStates", nx, N_CONTINUOUS_STATES);
    for (size_t i = 0; i < nx && status == fmi2OK; i++)
        x_nominal[i] = NOMINALS[i];
    return status;
}
#endif
