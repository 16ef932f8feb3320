/* FMI 2.0 Model Exchange functions of the native FMUs that have continuous states (the plant).

   Included at the end of fmi2_glue.c when the generated model_config.h defines MODEL_EXCHANGE:
   they are the FMI 2.0 form of the Model Exchange part of glue_common.c (shared with the FMI
   3.0 glue). The ME instance shares the co-simulation one's life cycle, variables, parameter
   checks, FMU state and misuse answers; after fmi2ExitInitializationMode it is in the glue's
   PHASE_STEP, which stands for both event mode and continuous-time mode (the FMU has no
   discrete state and no event indicator: the saturation acts on the input tau, and with the
   input held between the host's input changes the right-hand side is smooth;
   docs/hosting.md, "Model Exchange"). The states and derivatives are the variables
   model_compute_outputs writes (ME_STATE_VRS, ME_DERIVATIVE_VRS): the derivatives are those
   the co-simulation step integrates.
   Compiled on its own (a build that compiles every file of sources/) it is empty. */
#ifdef FLEXCOSIM_FMI2_GLUE

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2EnterEventMode");
    return check_me(inst, "fmi2EnterEventMode", 1);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    LIVE_INSTANCE(inst, c, "fmi2NewDiscreteStates");
    int status = check_me(inst, "fmi2NewDiscreteStates", 1);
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
    int status = check_me(inst, "fmi2CompletedIntegratorStep", 1);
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
    return me_set_time(inst, "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2SetContinuousStates");
    return me_set_states(inst, "fmi2SetContinuousStates", x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2GetDerivatives");
    return me_get_computed(inst, "fmi2GetDerivatives", DERIVATIVE_VRS, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    LIVE_INSTANCE(inst, c, "fmi2GetEventIndicators");
    (void)eventIndicators;
    return me_no_event_indicators(inst, "fmi2GetEventIndicators", ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2GetContinuousStates");
    return me_get_computed(inst, "fmi2GetContinuousStates", STATE_VRS, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    LIVE_INSTANCE(inst, c, "fmi2GetNominalsOfContinuousStates");
    return me_nominals(inst, "fmi2GetNominalsOfContinuousStates", x_nominal, nx);
}
#endif
