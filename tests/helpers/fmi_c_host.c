/* A minimal FMI 2.0 co-simulation host in C, for tests/hosts/test_hosts.py.
 *
 * Loads the three flexcosim FMUs (unzipped) with dlopen, runs the closed loop
 * reference -> controller -> plant -> controller at a fixed step with the Gauss-Seidel
 * exchange (the plant's theta and the reference first, then the controller's u, then the
 * plant's torque), and prints "t theta u" per communication point with 17 digits.
 *
 *   fmi_c_host STEP N_STEPS LAW INPUTS_IN_INIT
 *              REF_SO REF_URI REF_GUID VR_r VR_dr VR_ddr
 *              CTRL_SO CTRL_URI CTRL_GUID VR_y VR_r VR_dr VR_ddr VR_u VR_law
 *              PLANT_SO PLANT_URI PLANT_GUID VR_theta VR_tau
 *
 * INPUTS_IN_INIT = 1: connected inputs are set in initialisation mode (as our master and
 * libcosim do); 0: only after fmi2ExitInitializationMode, before the first doStep (allowed by
 * FMI 2.0, what several hosts do). The time of point k is k * STEP, the step
 * (k + 1) * STEP - k * STEP, as in flexcosim's master, so both hosts pass the same doubles.
 * Any FMI status other than fmi2OK ends the run with exit status 2.
 *
 *   fmi_c_host probe SO GUID URI [once|twice]
 *
 * Misuse of one FMU, for tests/fmus/test_fmu_twins.py (run in a child process, so that a crash
 * is an exit status): fmi2Instantiate with the resources URI given ("NULL" for NULL), one
 * step if an instance came back, fmi2FreeInstance twice and a call on the freed instance;
 * prints one line per call ("instantiate: instance" or "NULL", "doStep: <status>", ...).
 * With "once", fmi2FreeInstance is called once only; with "twice", twice and no call after
 * (pythonfmu's binary tells and ignores a second free, but a call on a freed instance is
 * undefined there).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    void *library;
    fmi2Component instance;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2GetRealTYPE *getReal;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2DoStepTYPE *doStep;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *freeInstance;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    va_start(args, message);
    fprintf(stderr, "[%s] %s: ", name, category);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
    (void)status;
}

static void check(fmi2Status status, const char *call) {
    if (status != fmi2OK) {
        fprintf(stderr, "%s returned status %d\n", call, (int)status);
        exit(2);
    }
}

static void *symbol(Fmu *fmu, const char *name) {
    void *address = dlsym(fmu->library, name);
    if (!address) {
        fprintf(stderr, "missing symbol %s\n", name);
        exit(1);
    }
    return address;
}

static void load(Fmu *fmu, const char *so, const char *uri, const char *guid, const char *name) {
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmu->library = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!fmu->library) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        exit(1);
    }
    fmu->instantiate = (fmi2InstantiateTYPE *)symbol(fmu, "fmi2Instantiate");
    fmu->setupExperiment = (fmi2SetupExperimentTYPE *)symbol(fmu, "fmi2SetupExperiment");
    fmu->enterInitializationMode =
        (fmi2EnterInitializationModeTYPE *)symbol(fmu, "fmi2EnterInitializationMode");
    fmu->exitInitializationMode =
        (fmi2ExitInitializationModeTYPE *)symbol(fmu, "fmi2ExitInitializationMode");
    fmu->getReal = (fmi2GetRealTYPE *)symbol(fmu, "fmi2GetReal");
    fmu->setReal = (fmi2SetRealTYPE *)symbol(fmu, "fmi2SetReal");
    fmu->setInteger = (fmi2SetIntegerTYPE *)symbol(fmu, "fmi2SetInteger");
    fmu->doStep = (fmi2DoStepTYPE *)symbol(fmu, "fmi2DoStep");
    fmu->terminate = (fmi2TerminateTYPE *)symbol(fmu, "fmi2Terminate");
    fmu->freeInstance = (fmi2FreeInstanceTYPE *)symbol(fmu, "fmi2FreeInstance");
    fmu->instance = fmu->instantiate(name, fmi2CoSimulation, guid, uri, &callbacks, fmi2False,
                                     fmi2False);
    if (!fmu->instance) {
        fprintf(stderr, "fmi2Instantiate failed for %s\n", name);
        exit(1);
    }
    check(fmu->setupExperiment(fmu->instance, fmi2False, 0.0, 0.0, fmi2False, 0.0),
          "fmi2SetupExperiment");
    check(fmu->enterInitializationMode(fmu->instance), "fmi2EnterInitializationMode");
}

typedef struct {
    fmi2ValueReference r[3], y_r[4], u, law, theta, tau;
} References;

/* The Gauss-Seidel exchange at one point: r, theta -> controller; u -> plant. */
static void exchange(Fmu *ref, Fmu *ctrl, Fmu *plant, const References *vr, double *theta,
                     double *u) {
    double values[4];
    check(ref->getReal(ref->instance, vr->r, 3, values + 1), "fmi2GetReal(reference)");
    check(plant->getReal(plant->instance, &vr->theta, 1, values), "fmi2GetReal(plant)");
    check(ctrl->setReal(ctrl->instance, vr->y_r, 4, values), "fmi2SetReal(controller)");
    check(ctrl->getReal(ctrl->instance, &vr->u, 1, u), "fmi2GetReal(controller)");
    check(plant->setReal(plant->instance, &vr->tau, 1, u), "fmi2SetReal(plant)");
    *theta = values[0];
}

static int probe(const char *so, const char *guid, const char *uri, int frees) {
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    Fmu fmu;
    fmu.library = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!fmu.library) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
    fmu.instantiate = (fmi2InstantiateTYPE *)symbol(&fmu, "fmi2Instantiate");
    fmu.setupExperiment = (fmi2SetupExperimentTYPE *)symbol(&fmu, "fmi2SetupExperiment");
    fmu.enterInitializationMode =
        (fmi2EnterInitializationModeTYPE *)symbol(&fmu, "fmi2EnterInitializationMode");
    fmu.exitInitializationMode =
        (fmi2ExitInitializationModeTYPE *)symbol(&fmu, "fmi2ExitInitializationMode");
    fmu.doStep = (fmi2DoStepTYPE *)symbol(&fmu, "fmi2DoStep");
    fmu.freeInstance = (fmi2FreeInstanceTYPE *)symbol(&fmu, "fmi2FreeInstance");
    fmu.instance = fmu.instantiate("probe", fmi2CoSimulation, guid,
                                   strcmp(uri, "NULL") == 0 ? NULL : uri, &callbacks, fmi2False,
                                   fmi2True);
    printf("instantiate: %s\n", fmu.instance ? "instance" : "NULL");
    fflush(stdout);
    if (!fmu.instance)
        return 0;
    fmu.setupExperiment(fmu.instance, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmu.enterInitializationMode(fmu.instance);
    fmu.exitInitializationMode(fmu.instance);
    printf("doStep: %d\n", (int)fmu.doStep(fmu.instance, 0.0, 1e-3, fmi2True));
    fmu.freeInstance(fmu.instance);
    printf("freeInstance: done\n");
    fflush(stdout);
    if (frees == 1)
        return 0;
    fmu.freeInstance(fmu.instance);
    printf("freeInstance again: done\n");
    fflush(stdout);
    if (frees == 2)
        return 0;
    printf("doStep on the freed instance: %d\n", (int)fmu.doStep(fmu.instance, 1e-3, 1e-3, fmi2True));
    return 0;
}

int main(int argc, char **argv) {
    if ((argc == 5 || argc == 6) && strcmp(argv[1], "probe") == 0)
        return probe(argv[2], argv[3], argv[4],
                     argc < 6 ? 3 : strcmp(argv[5], "once") == 0 ? 1 : strcmp(argv[5], "twice") == 0 ? 2 : 3);
    if (argc != 25) {
        fprintf(stderr, "usage: see the comment at the top of fmi_c_host.c (%d args)\n", argc);
        return 1;
    }
    double step = atof(argv[1]);
    long n_steps = atol(argv[2]);
    fmi2Integer law = atoi(argv[3]);
    int inputs_in_init = atoi(argv[4]);
    References vr;
    Fmu ref, ctrl, plant;
    for (int i = 0; i < 3; i++) vr.r[i] = (fmi2ValueReference)atol(argv[8 + i]);
    for (int i = 0; i < 4; i++) vr.y_r[i] = (fmi2ValueReference)atol(argv[14 + i]);
    vr.u = (fmi2ValueReference)atol(argv[18]);
    vr.law = (fmi2ValueReference)atol(argv[19]);
    vr.theta = (fmi2ValueReference)atol(argv[23]);
    vr.tau = (fmi2ValueReference)atol(argv[24]);

    load(&ref, argv[5], argv[6], argv[7], "reference");
    load(&ctrl, argv[11], argv[12], argv[13], "controller");
    load(&plant, argv[20], argv[21], argv[22], "plant");
    check(ctrl.setInteger(ctrl.instance, &vr.law, 1, &law), "fmi2SetInteger(controller.law)");

    double theta, u;
    if (inputs_in_init) exchange(&ref, &ctrl, &plant, &vr, &theta, &u);
    check(ref.exitInitializationMode(ref.instance), "fmi2ExitInitializationMode(reference)");
    check(ctrl.exitInitializationMode(ctrl.instance), "fmi2ExitInitializationMode(controller)");
    check(plant.exitInitializationMode(plant.instance), "fmi2ExitInitializationMode(plant)");

    for (long k = 0; k <= n_steps; k++) {
        double t = k * step;
        exchange(&ref, &ctrl, &plant, &vr, &theta, &u);
        printf("%.17g %.17g %.17g\n", t, theta, u);
        if (k == n_steps) break;
        double h = (k + 1) * step - t;
        check(ref.doStep(ref.instance, t, h, fmi2True), "fmi2DoStep(reference)");
        check(ctrl.doStep(ctrl.instance, t, h, fmi2True), "fmi2DoStep(controller)");
        check(plant.doStep(plant.instance, t, h, fmi2True), "fmi2DoStep(plant)");
    }
    Fmu *all[3] = {&ref, &ctrl, &plant};
    for (int i = 0; i < 3; i++) {
        check(all[i]->terminate(all[i]->instance), "fmi2Terminate");
        all[i]->freeInstance(all[i]->instance);
    }
    return 0;
}
