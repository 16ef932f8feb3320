/* FMI 2.0 co-simulation glue shared by the compiled flexcosim FMUs, written once.

   The same semantics as the pythonfmu FMUs' glue (fmus/common/fmu_glue.py, docs/hosting.md):
   - variables in arrays indexed by value reference, start values from the generated table;
   - parameters validated when initialisation ends, by the rules generated from the Python
     declarations (ranges, integrality, cross rules); a bad one is logged at fmi2Error in one
     line naming the FMU, the instance, the parameter, its value and what is allowed, and the
     call returns fmi2Error; a fixed parameter cannot be set once initialisation has ended;
   - a doStep must start at the FMU's own time with a step that advances it; a NaN or
     infinite input is refused there, naming the variable and the time;
   - outputs are computed lazily: setting a variable marks them stale, reading an output
     refreshes them once;
   - the whole state (variables, time, model state) is saved, restored and serialised.
   Messages go to the host's logger and to standard error, as the pythonfmu FMUs do. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_ENUMERATION };
enum { CAUSALITY_PARAMETER, CAUSALITY_CALCULATED_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT,
       CAUSALITY_LOCAL };
enum { VARIABILITY_CONSTANT, VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE,
       VARIABILITY_CONTINUOUS };

typedef struct {
    const char *name;
    int type;
    int causality;
    int variability;
    double start; /* Real start, or the Integer/Boolean/Enumeration start as a double */
} VariableInfo;

static const VariableInfo VARIABLES[N_VARIABLES] = {MODEL_VARIABLE_TABLE};

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP, PHASE_TERMINATED } Phase;

/* The part of an instance that an FMU state holds (followed by the model's state). */
typedef struct {
    Values values;
    int model_started;
    int outputs_stale;
} Saved;

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    char name[256];
    int logging_on;
    Phase phase;
    Saved saved;
    void *model;
} Instance;

#define SERIAL_MAGIC 0x464c4358u /* "FLCX" */

/* A doStep must start at the FMU's time within this fraction of max(|t|, h) (the rounding of
   the host's time arithmetic). */
#define COMMUNICATION_POINT_TOLERANCE 1e-9

typedef struct {
    uint32_t magic;
    uint32_t model_state_size;
    char guid[64];
    uint64_t checksum; /* FNV-1a of the state's bytes: a damaged state is refused, not restored */
} SerialHeader;

static uint64_t fnv1a(const unsigned char *bytes, size_t size) {
    uint64_t hash = 14695981039346656037ull;
    for (size_t i = 0; i < size; i++)
        hash = (hash ^ bytes[i]) * 1099511628211ull;
    return hash;
}

/* ---- messages ---------------------------------------------------------------------------- */

static void message_vappend(Message *m, const char *format, va_list args) {
    size_t room = sizeof m->text - m->length;
    int written = vsnprintf(m->text + m->length, room, format, args);
    if (written > 0)
        m->length += (size_t)written < room ? (size_t)written : room - 1;
}

void message_append(Message *m, const char *format, ...) {
    va_list args;
    va_start(args, format);
    message_vappend(m, format, args);
    va_end(args);
}

void message_problem(Message *m, const char *format, ...) {
    va_list args;
    if (m->length)
        message_append(m, "; ");
    va_start(args, format);
    message_vappend(m, format, args);
    va_end(args);
}

/* Python's repr(float): the shortest digits that read back to x, exponent form below 1e-4
   and from 1e16 on, ".0" after an integral value. */
const char *python_repr(double x, char *buffer) {
    char text[40], digits[24];
    int precision, exponent, n = 0;
    if (isnan(x))
        return strcpy(buffer, "nan");
    if (isinf(x))
        return strcpy(buffer, x > 0 ? "inf" : "-inf");
    if (x == 0.0)
        return strcpy(buffer, signbit(x) ? "-0.0" : "0.0");
    for (precision = 1; precision < 17; precision++) {
        snprintf(text, sizeof text, "%.*e", precision - 1, x);
        if (strtod(text, NULL) == x)
            break;
    }
    snprintf(text, sizeof text, "%.*e", precision - 1, x);
    const char *p = text + (text[0] == '-');
    for (; *p != 'e'; p++)
        if (*p != '.')
            digits[n++] = *p;
    while (n > 1 && digits[n - 1] == '0')
        n--;
    digits[n] = '\0';
    exponent = atoi(p + 1);
    char *out = buffer;
    if (x < 0)
        *out++ = '-';
    if (exponent < -4 || exponent >= 16) {
        *out++ = digits[0];
        if (n > 1) {
            *out++ = '.';
            memcpy(out, digits + 1, (size_t)n - 1);
            out += n - 1;
        }
        sprintf(out, "e%c%02d", exponent < 0 ? '-' : '+', abs(exponent));
    } else if (exponent < 0) {
        out += sprintf(out, "0.");
        for (int i = -1; i > exponent; i--)
            *out++ = '0';
        strcpy(out, digits);
    } else if (exponent + 1 >= n) {
        memcpy(out, digits, (size_t)n);
        out += n;
        for (int i = n; i <= exponent; i++)
            *out++ = '0';
        strcpy(out, ".0");
    } else {
        memcpy(out, digits, (size_t)exponent + 1);
        out += exponent + 1;
        *out++ = '.';
        strcpy(out, digits + exponent + 1);
    }
    return buffer;
}

static fmi2Status fail(Instance *inst, const char *text) {
    char line[4400];
    snprintf(line, sizeof line, "%s '%s': %s", MODEL_IDENTIFIER_STRING, inst->name, text);
    if (inst->logger)
        inst->logger(inst->environment, inst->name, fmi2Error, "logStatusError", "%s", line);
    fprintf(stderr, "%s\n", line);
    fflush(stderr);
    return fmi2Error;
}

static fmi2Status failf(Instance *inst, const char *format, ...) {
    Message m = {{0}, 0};
    va_list args;
    va_start(args, format);
    message_vappend(&m, format, args);
    va_end(args);
    return fail(inst, m.text);
}

/* ---- the model's life cycle ------------------------------------------------------------- */

static void set_start_values(Instance *inst) {
    Values *v = &inst->saved.values;
    memset(v, 0, sizeof *v);
    for (int vr = 0; vr < N_VARIABLES; vr++) {
        if (VARIABLES[vr].type == TYPE_REAL)
            v->real[vr] = VARIABLES[vr].start;
        else
            v->integer[vr] = (int)VARIABLES[vr].start;
    }
    inst->saved.model_started = 0;
    inst->saved.outputs_stale = 1;
}

/* A number as the Python models write it in messages: 2 for 2.0, else repr. */
static const char *number_text(double x, char *buffer) {
    if (isfinite(x) && x == floor(x) && fabs(x) < 1e15) {
        snprintf(buffer, 32, "%.0f", x);
        return buffer;
    }
    return python_repr(x, buffer);
}

/* One declared parameter: its range, open ends, integrality and the sentence of its error. */
typedef struct {
    int vr, integral;
    double minimum, maximum;
    int min_open, max_open, odd;
    const char *allowed;
} ParameterRule;

/* A condition on several parameters (value references, -1 ends), reported on the first. */
#define MAX_RULE_NAMES 12
typedef struct {
    int names[MAX_RULE_NAMES + 1];
    const char *text;
} CrossRule;

static const ParameterRule PARAMETER_TABLE[] = {PARAMETER_RULES};
#define N_PARAMETER_RULES ((int)(sizeof PARAMETER_TABLE / sizeof PARAMETER_TABLE[0]))
static const CrossRule CROSS_TABLE[] = {CROSS_RULES {{-1}, NULL}};

static int out_of_range(const ParameterRule *rule, double x) {
    int bad = x < rule->minimum || x > rule->maximum;
    bad = bad || (rule->min_open && x == rule->minimum) || (rule->max_open && x == rule->maximum);
    bad = bad || (rule->integral && x != floor(x));
    return bad || (rule->odd && x == floor(x) && fmod(x, 2.0) == 0.0);
}

static void check_cross_rule(const CrossRule *rule, const int *valid, const double *numbers,
                             Message *problems) {
    char value[32];
    for (int i = 0; rule->names[i] >= 0; i++)
        if (!valid[rule->names[i]])
            return; /* an individual problem is reported already */
    int first = rule->names[0], holds = model_cross_rule_holds(first, numbers);
    if (holds == 1)
        return;
    if (holds < 0) {
        message_problem(problems, "parameter %s: the rule '%s' has no C check", VARIABLES[first].name,
                        rule->text);
        return;
    }
    message_problem(problems, "parameter %s = %s is out of range: %s (", VARIABLES[first].name,
                    number_text(numbers[first], value), rule->text);
    for (int i = 1; rule->names[i] >= 0; i++)
        message_append(problems, "%s%s = %s", i > 1 ? ", " : "", VARIABLES[rule->names[i]].name,
                       number_text(numbers[rule->names[i]], value));
    message_append(problems, ")");
}

/* Every problem of the parameter values, in the order of the Python validator: each
   parameter, then the cross rules on parameters that are valid one by one. */
static void check_parameters(const Values *v, Message *problems) {
    int valid[N_VARIABLES] = {0};
    double numbers[N_VARIABLES] = {0};
    char value[32];
    for (int i = 0; i < N_PARAMETER_RULES; i++) {
        const ParameterRule *rule = &PARAMETER_TABLE[i];
        double x = VARIABLES[rule->vr].type == TYPE_REAL ? v->real[rule->vr] : v->integer[rule->vr];
        if (!isfinite(x))
            message_problem(problems, "parameter %s = %s is not finite: %s",
                            VARIABLES[rule->vr].name, number_text(x, value), rule->allowed);
        else if (out_of_range(rule, x))
            message_problem(problems, "parameter %s = %s is out of range: %s",
                            VARIABLES[rule->vr].name, number_text(x, value), rule->allowed);
        else {
            valid[rule->vr] = 1;
            numbers[rule->vr] = x;
        }
    }
    for (const CrossRule *rule = CROSS_TABLE; rule->text; rule++)
        check_cross_rule(rule, valid, numbers, problems);
}

/* Validate the parameters and build the model, unless it is built already. */
static fmi2Status ensure_started(Instance *inst) {
    Message problems = {{0}, 0};
    if (inst->saved.model_started)
        return fmi2OK;
    check_parameters(&inst->saved.values, &problems);
    if (problems.length)
        return fail(inst, problems.text);
    model_start(&inst->saved.values, inst->model);
    return fmi2OK;
}

static fmi2Status refresh_outputs(Instance *inst) {
    if (!inst->saved.model_started) { /* initialisation: outputs follow the parameters so far */
        fmi2Status status = ensure_started(inst);
        if (status != fmi2OK)
            return status;
    }
    model_compute_outputs(&inst->saved.values, inst->model);
    inst->saved.outputs_stale = 0;
    return fmi2OK;
}

static int is_output(int vr) {
    int causality = VARIABLES[vr].causality;
    return causality == CAUSALITY_OUTPUT || causality == CAUSALITY_CALCULATED_PARAMETER;
}

/* ---- FMI functions: instance ------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    const char *name = instanceName ? instanceName : "";
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    void *environment = functions ? functions->componentEnvironment : NULL;
    const char *problem = NULL;
    if (fmuType != fmi2CoSimulation)
        problem = "fmi2Instantiate: only co-simulation is supported";
    else if (fmuGUID && strcmp(fmuGUID, MODEL_GUID) != 0)
        problem = "fmi2Instantiate: the GUID does not match this FMU's modelDescription.xml";
    if (problem) {
        if (logger)
            logger(environment, name, fmi2Error, "logStatusError", "%s '%s': %s",
                   MODEL_IDENTIFIER_STRING, name, problem);
        fprintf(stderr, "%s '%s': %s\n", MODEL_IDENTIFIER_STRING, name, problem);
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst)
        return NULL;
    inst->model = calloc(1, MODEL_STATE_SIZE ? MODEL_STATE_SIZE : 1);
    if (!inst->model) {
        free(inst);
        return NULL;
    }
    inst->logger = logger;
    inst->environment = environment;
    snprintf(inst->name, sizeof inst->name, "%s", name);
    inst->logging_on = loggingOn;
    inst->phase = PHASE_INSTANTIATED;
    set_start_values(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (!inst)
        return;
    free(inst->model);
    free(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    ((Instance *)c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    Instance *inst = c;
    if (inst->phase != PHASE_INSTANTIATED)
        return fail(inst, "fmi2SetupExperiment called after initialisation started");
    inst->saved.values.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst->phase != PHASE_INSTANTIATED)
        return fail(inst, "fmi2EnterInitializationMode called twice or after initialisation");
    inst->phase = PHASE_INITIALIZATION;
    inst->saved.model_started = 0;
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst->phase != PHASE_INITIALIZATION)
        return fail(inst, "fmi2ExitInitializationMode called outside initialisation mode");
    inst->saved.model_started = 0;
    fmi2Status status = ensure_started(inst);
    if (status != fmi2OK)
        return status;
    inst->saved.model_started = 1;
    inst->saved.outputs_stale = 1;
    inst->phase = PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Instance *)c)->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = c;
    inst->phase = PHASE_INSTANTIATED;
    set_start_values(inst);
    memset(inst->model, 0, MODEL_STATE_SIZE);
    return fmi2OK;
}

/* ---- FMI functions: getting and setting values ------------------------------------------ */

static fmi2Status check_reference(Instance *inst, fmi2ValueReference vr, int real) {
    if (vr < N_VARIABLES && ((VARIABLES[vr].type == TYPE_REAL) == real))
        return fmi2OK;
    return failf(inst, "Variable with valueReference=%u is not of type %s!", (unsigned)vr,
                 real ? "Real" : "Integer");
}

static fmi2Status refresh_if_needed(Instance *inst, const fmi2ValueReference vr[], size_t nvr) {
    if (!inst->saved.outputs_stale)
        return fmi2OK;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] < N_VARIABLES && is_output((int)vr[i]))
            return refresh_outputs(inst);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *inst = c;
    fmi2Status status = refresh_if_needed(inst, vr, nvr);
    for (size_t i = 0; i < nvr && status == fmi2OK; i++) {
        status = check_reference(inst, vr[i], 1);
        if (status == fmi2OK)
            value[i] = inst->saved.values.real[vr[i]];
    }
    return status;
}

static fmi2Status get_integers(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                               int value[]) {
    for (size_t i = 0; i < nvr; i++) {
        fmi2Status status = check_reference(inst, vr[i], 0);
        if (status != fmi2OK)
            return status;
        value[i] = inst->saved.values.integer[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return get_integers(c, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return get_integers(c, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)value;
    return nvr ? failf(c, "Variable with valueReference=%u is not of type String!",
                       (unsigned)vr[0]) : fmi2OK;
}

/* Python's repr() of a variable's value: a float, an int, True or False. */
static const char *value_repr(const Instance *inst, int vr, char *buffer) {
    const Values *v = &inst->saved.values;
    if (VARIABLES[vr].type == TYPE_REAL)
        return python_repr(v->real[vr], buffer);
    if (VARIABLES[vr].type == TYPE_BOOLEAN)
        return strcpy(buffer, v->integer[vr] ? "True" : "False");
    snprintf(buffer, 32, "%d", v->integer[vr]);
    return buffer;
}

/* A variable the host may set now: an input at any time, a parameter before the steps. */
static fmi2Status check_settable(Instance *inst, fmi2ValueReference vr, int real) {
    char text[32];
    fmi2Status status = check_reference(inst, vr, real);
    if (status != fmi2OK)
        return status;
    int causality = VARIABLES[vr].causality;
    if (causality == CAUSALITY_INPUT)
        return fmi2OK;
    if (causality == CAUSALITY_PARAMETER) {
        if (inst->phase == PHASE_INSTANTIATED || inst->phase == PHASE_INITIALIZATION
            || VARIABLES[vr].variability == VARIABILITY_TUNABLE)
            return fmi2OK;
        return failf(inst, "parameter %s is fixed: it can be set only before initialisation ends "
                     "(value %s kept)", VARIABLES[vr].name, value_repr(inst, (int)vr, text));
    }
    return failf(inst, "Variable with valueReference=%u is not a settable %s", (unsigned)vr,
                 real ? "Real" : "Integer");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        fmi2Status status = check_settable(inst, vr[i], 1);
        if (status != fmi2OK)
            return status;
        inst->saved.values.real[vr[i]] = value[i];
    }
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

static fmi2Status set_integers(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                               const int value[], int boolean) {
    for (size_t i = 0; i < nvr; i++) {
        fmi2Status status = check_settable(inst, vr[i], 0);
        if (status != fmi2OK)
            return status;
        inst->saved.values.integer[vr[i]] = boolean ? value[i] != 0 : value[i];
    }
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return set_integers(c, vr, nvr, value, 0);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return set_integers(c, vr, nvr, value, 1);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)value;
    return nvr ? failf(c, "Variable with valueReference=%u is not of type String!",
                       (unsigned)vr[0]) : fmi2OK;
}

/* ---- FMI functions: the step ------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *inst = c;
    Values *v = &inst->saved.values;
    char a[32], b[32];
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (inst->phase != PHASE_STEP || !inst->saved.model_started)
        return fail(inst, inst->phase == PHASE_TERMINATED ? "doStep called after fmi2Terminate"
                                                          : "doStep called before initialisation ended");
    if (!(0.0 < h && h < INFINITY))
        return failf(inst, "communication step size %s at t = %s s: must be > 0",
                     python_repr(h, a), python_repr(t, b));
    if (!(fabs(t - v->time) <= COMMUNICATION_POINT_TOLERANCE * (h > fabs(v->time) ? h : fabs(v->time))))
        return failf(inst, "doStep at t = %s s: the communication point must be the FMU's current "
                     "time t = %s s", python_repr(t, a), python_repr(v->time, b));
    if (t + h == t)
        return failf(inst, "communication step size %s at t = %s s is too small to advance the time",
                     python_repr(h, a), python_repr(t, b));
    for (int vr = 0; vr < N_VARIABLES; vr++) {
        double x = v->real[vr];
        if (VARIABLES[vr].causality == CAUSALITY_INPUT && x - x != 0.0)
            return failf(inst, "input %s = %s is not finite at t = %s s", VARIABLES[vr].name,
                         python_repr(x, a), python_repr(t, b));
    }
    Message error = {{0}, 0};
    if (model_advance(v, inst->model, t, h, &error) != 0)
        return failf(inst, "step from t = %s s failed: %s", python_repr(t, a), error.text);
    v->time = t + h;
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return fail(c, "fmi2CancelStep: doStep never returns fmi2Pending");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail(c, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail(c, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail(c, "fmi2GetDirectionalDerivative: providesDirectionalDerivative is false");
}

static fmi2Status no_status(fmi2Component c, const char *what) {
    return failf(c, "%s: doStep is synchronous, there is no asynchronous status", what);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s == fmi2LastSuccessfulTime) {
        *value = ((Instance *)c)->saved.values.time;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetStringStatus");
}

/* ---- FMI functions: FMU state ----------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = c;
    unsigned char *copy = *FMUstate ? *FMUstate : malloc(sizeof(Saved) + MODEL_STATE_SIZE);
    if (!copy)
        return fail(inst, "fmi2GetFMUstate: out of memory");
    memcpy(copy, &inst->saved, sizeof(Saved));
    memcpy(copy + sizeof(Saved), inst->model, MODEL_STATE_SIZE);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = c;
    const unsigned char *copy = FMUstate;
    if (!copy)
        return fail(inst, "fmi2SetFMUstate: no state given");
    memcpy(&inst->saved, copy, sizeof(Saved));
    memcpy(inst->model, copy + sizeof(Saved), MODEL_STATE_SIZE);
    inst->saved.outputs_stale = 1;
    if (inst->saved.model_started)
        model_state_restored(inst->model);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    *size = sizeof(SerialHeader) + sizeof(Saved) + MODEL_STATE_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    SerialHeader header = {SERIAL_MAGIC, (uint32_t)MODEL_STATE_SIZE, {0}, 0};
    if (size < sizeof header + sizeof(Saved) + MODEL_STATE_SIZE)
        return fail(c, "fmi2SerializeFMUstate: the buffer is smaller than fmi2SerializedFMUstateSize");
    snprintf(header.guid, sizeof header.guid, "%s", MODEL_GUID);
    header.checksum = fnv1a(FMUstate, sizeof(Saved) + MODEL_STATE_SIZE);
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, FMUstate, sizeof(Saved) + MODEL_STATE_SIZE);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    SerialHeader header;
    if (size != sizeof header + sizeof(Saved) + MODEL_STATE_SIZE)
        return fail(c, "fmi2DeSerializeFMUstate: the data is not a state of this FMU (wrong size)");
    memcpy(&header, serializedState, sizeof header);
    if (header.magic != SERIAL_MAGIC || header.model_state_size != MODEL_STATE_SIZE
        || strncmp(header.guid, MODEL_GUID, sizeof header.guid) != 0)
        return fail(c, "fmi2DeSerializeFMUstate: the data is not a state of this FMU");
    if (header.checksum != fnv1a((const unsigned char *)serializedState + sizeof header,
                                 sizeof(Saved) + MODEL_STATE_SIZE))
        return fail(c, "fmi2DeSerializeFMUstate: the state is damaged (its checksum does not match)");
    unsigned char *copy = *FMUstate ? *FMUstate : malloc(sizeof(Saved) + MODEL_STATE_SIZE);
    if (!copy)
        return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState + sizeof header, sizeof(Saved) + MODEL_STATE_SIZE);
    *FMUstate = copy;
    return fmi2OK;
}
