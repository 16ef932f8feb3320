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
   - the whole state (the phase of the FMI state machine, variables, time, model state) is
     saved, restored and serialised; a state is checked on every use (its tag, its FMU, its
     checksum), so a freed state, another FMU's or a damaged one is refused, not restored;
   - every call checks that its instance is a live one of this FMU (NULL, freed or another
     FMU's instance: fmi2Error and a line on standard error, no crash where it can be told);
   - a setter checks every value reference first and sets nothing if one is refused.
   Messages go to the host's logger when logging is on and the category logStatusError is
   enabled (FMI 2.0's loggingOn and fmi2SetDebugLogging, as the pythonfmu FMUs do), and always
   to standard error. The message is passed as the logger's format, with '%' doubled and no
   arguments, so that a host that formats and one that does not show the same line. */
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
    uint32_t tag; /* INSTANCE_TAG while the instance lives, 0 once freed */
    const char *owner; /* OWNER of the library that made it: another FMU's instance differs */
    int logging_on;
    int log_errors; /* the category logStatusError is enabled (fmi2SetDebugLogging) */
    int model_exchange; /* instantiated as fmi2ModelExchange (fmi2_model_exchange.c) */
    Phase phase;
    Saved saved;
    void *model;
    /* The message of a step that failed half-way, "" if none: doStep is refused until
       fmi2SetFMUstate or fmi2Reset (not part of a state). */
    Message failure;
} Instance;

#define INSTANCE_TAG 0x464c4349u /* "FLCI" */
#define STATE_TAG 0x464c4358u /* "FLCX": an FMU state, in memory and serialised */
#define FREED_STATE_TAG 0x46524545u /* "FREE": written into a state by fmi2FreeFMUstate */

/* This library's identity (its address differs in every loaded FMU binary). */
static const char OWNER[] = MODEL_GUID;

/* A doStep must start at the FMU's time within this fraction of max(|t|, h) (the rounding of
   the host's time arithmetic). */
#define COMMUNICATION_POINT_TOLERANCE 1e-9

/* An FMU state, as fmi2GetFMUstate makes it and fmi2SerializeFMUstate writes it: this header,
   then a StateBody, then the model's MODEL_STATE_SIZE bytes. The header names the FMU (GUID)
   and its layout and checks the bytes that follow; it is checked on every use of the state. */
typedef struct {
    uint32_t tag;
    uint32_t model_state_size;
    char guid[64];
    uint64_t checksum; /* FNV-1a of the bytes after the header: a damaged state is refused */
} StateHeader;

typedef struct {
    int32_t phase; /* the FMI state machine's phase: a fresh instance continues from the state */
    int32_t body_size; /* sizeof(StateBody): the layout of this glue */
    Saved saved;
} StateBody;

#define STATE_PAYLOAD (sizeof(StateBody) + MODEL_STATE_SIZE)
#define STATE_SIZE (sizeof(StateHeader) + STATE_PAYLOAD)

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

/* One error line: to the host's logger if logging_on and the category allow it (with '%'
   doubled, the line is its own format), and to standard error. */
static void log_error(fmi2CallbackLogger logger, fmi2ComponentEnvironment environment,
                      const char *instance_name, int logging_on, const char *line) {
    char format[8900];
    size_t n = 0;
    if (logger && logging_on) {
        for (const char *p = line; *p && n + 2 < sizeof format; p++) {
            if (*p == '%')
                format[n++] = '%';
            format[n++] = *p;
        }
        format[n] = '\0';
        logger(environment, instance_name, fmi2Error, "logStatusError", format);
    }
    fprintf(stderr, "%s\n", line);
    fflush(stderr);
}

static fmi2Status fail(Instance *inst, const char *text) {
    char line[4400];
    snprintf(line, sizeof line, "%s '%s': %s", MODEL_IDENTIFIER_STRING, inst->name, text);
    log_error(inst->logger, inst->environment, inst->name, inst->logging_on && inst->log_errors,
              line);
    return fmi2Error;
}

/* The instance c if it is a live instance of this FMU, else NULL after a line on standard
   error (there is no logger to use). A freed instance is told while its memory still holds
   the cleared tag (the allocator may reuse it: FMI 2.0 leaves such calls undefined). */
static Instance *live_instance(fmi2Component c, const char *call) {
    Instance *inst = c;
    if (inst && inst->tag == INSTANCE_TAG && inst->owner == OWNER)
        return inst;
    fprintf(stderr, "%s: %s called with %s\n", MODEL_IDENTIFIER_STRING, call,
            inst ? "an instance that is freed or not one of this FMU" : "no instance (NULL)");
    fflush(stderr);
    return NULL;
}

#define LIVE_INSTANCE(inst, c, call)                                                           \
    Instance *inst = live_instance(c, call);                                                    \
    if (!inst)                                                                                 \
    return fmi2Error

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

static int is_computed(int vr) {
    int causality = VARIABLES[vr].causality;
    return causality == CAUSALITY_OUTPUT || causality == CAUSALITY_CALCULATED_PARAMETER
           || causality == CAUSALITY_LOCAL;
}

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
    char line[4400];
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
        snprintf(line, sizeof line, "%s '%s': %s", MODEL_IDENTIFIER_STRING, name, problem);
        log_error(logger, environment, name, loggingOn, line);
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
    inst->tag = INSTANCE_TAG;
    inst->owner = OWNER;
    inst->logging_on = loggingOn;
    inst->log_errors = 1;
    inst->model_exchange = fmuType == fmi2ModelExchange;
    inst->phase = PHASE_INSTANTIATED;
    set_start_values(inst);
    return inst;
}

/* A second call with the same instance is undefined in FMI 2.0: told (one line, nothing freed)
   while the freed memory still holds the cleared tag. */
void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = live_instance(c, "fmi2FreeInstance");
    if (!inst)
        return;
    *(volatile uint32_t *)&inst->tag = 0; /* volatile: a store before free() is otherwise dropped */
    free(inst->model);
    free(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetDebugLogging");
    inst->logging_on = loggingOn;
    inst->log_errors = nCategories == 0;
    for (size_t i = 0; i < nCategories && categories; i++)
        if (categories[i] && strcmp(categories[i], "logStatusError") == 0)
            inst->log_errors = 1;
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
    if (inst->phase != PHASE_INSTANTIATED)
        return fail(inst, "fmi2EnterInitializationMode called twice or after initialisation");
    inst->phase = PHASE_INITIALIZATION;
    inst->saved.model_started = 0;
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2ExitInitializationMode");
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
    LIVE_INSTANCE(inst, c, "fmi2Terminate");
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    LIVE_INSTANCE(inst, c, "fmi2Reset");
    inst->phase = PHASE_INSTANTIATED;
    inst->failure.length = 0;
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
        if (vr[i] < N_VARIABLES && is_computed((int)vr[i]))
            return refresh_outputs(inst);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetReal");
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
    LIVE_INSTANCE(inst, c, "fmi2GetInteger");
    return get_integers(inst, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetBoolean");
    return get_integers(inst, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    LIVE_INSTANCE(inst, c, "fmi2GetString");
    (void)value;
    return nvr ? failf(inst, "Variable with valueReference=%u is not of type String!",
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
    LIVE_INSTANCE(inst, c, "fmi2SetReal");
    for (size_t i = 0; i < nvr; i++) { /* all or nothing: every reference checked first */
        fmi2Status status = check_settable(inst, vr[i], 1);
        if (status != fmi2OK)
            return status;
    }
    for (size_t i = 0; i < nvr; i++) {
        inst->saved.values.real[vr[i]] = value[i];
        for (int k = 0; k < MAX_INPUT_DERIVATIVE_ORDER; k++) /* a new value: its derivatives go */
            inst->saved.values.input_derivative[k][vr[i]] = 0.0;
    }
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

static fmi2Status set_integers(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                               const int value[], int boolean) {
    for (size_t i = 0; i < nvr; i++) { /* all or nothing: every reference checked first */
        fmi2Status status = check_settable(inst, vr[i], 0);
        if (status != fmi2OK)
            return status;
    }
    for (size_t i = 0; i < nvr; i++)
        inst->saved.values.integer[vr[i]] = boolean ? value[i] != 0 : value[i];
    inst->saved.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetInteger");
    return set_integers(inst, vr, nvr, value, 0);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetBoolean");
    return set_integers(inst, vr, nvr, value, 1);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    LIVE_INSTANCE(inst, c, "fmi2SetString");
    (void)value;
    return nvr ? failf(inst, "Variable with valueReference=%u is not of type String!",
                       (unsigned)vr[0]) : fmi2OK;
}

/* ---- FMI functions: the step ------------------------------------------------------------ */

/* After a step of h with input derivatives: each input takes its polynomial's value at the
   step's end and its first derivative the polynomial's slope there, so that the outputs at the
   new point (tau_applied) and a following step without a new set continue the same curve. */
static void advance_inputs(Values *v, double h) {
    for (int vr = 0; vr < N_VARIABLES; vr++) {
        if (VARIABLES[vr].causality != CAUSALITY_INPUT || VARIABLES[vr].type != TYPE_REAL)
            continue;
        v->real[vr] = input_at(v, vr, h);
        v->input_derivative[0][vr] += h * v->input_derivative[1][vr];
    }
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    LIVE_INSTANCE(inst, c, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    Values *v = &inst->saved.values;
    char a[32], b[32];
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (inst->model_exchange)
        return fail(inst, "doStep called on a model exchange instance");
    if (inst->phase != PHASE_STEP || !inst->saved.model_started)
        return fail(inst, inst->phase == PHASE_TERMINATED ? "doStep called after fmi2Terminate"
                                                          : "doStep called before initialisation ended");
    if (inst->failure.length)
        return failf(inst, "doStep refused until fmi2SetFMUstate or fmi2Reset, after: %s",
                     inst->failure.text);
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
    if (model_advance(v, inst->model, t, h, &error) != 0) {
        message_append(&inst->failure, "step from t = %s s failed: %s", python_repr(t, a),
                       error.text);
        return fail(inst, inst->failure.text);
    }
    v->time = t + h;
    if (v->input_derivatives_set) /* the inputs move on along their polynomials */
        advance_inputs(v, h);
    inst->saved.outputs_stale = 1;
    return fmi2OK;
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

/* ---- FMU states: capture, check, restore (the FMI version's functions call these) ------- */

static uint64_t state_checksum(const unsigned char *state) {
    return fnv1a(state + sizeof(StateHeader), STATE_PAYLOAD);
}

/* Write the instance's whole state into state (STATE_SIZE bytes). */
static void state_capture(const Instance *inst, unsigned char *state) {
    StateHeader header = {STATE_TAG, (uint32_t)MODEL_STATE_SIZE, {0}, 0};
    StateBody body;
    memset(&body, 0, sizeof body);
    body.phase = (int32_t)inst->phase;
    body.body_size = (int32_t)sizeof(StateBody);
    body.saved = inst->saved;
    snprintf(header.guid, sizeof header.guid, "%s", MODEL_GUID);
    memcpy(state + sizeof header, &body, sizeof body);
    memcpy(state + sizeof header + sizeof body, inst->model, MODEL_STATE_SIZE);
    header.checksum = state_checksum(state);
    memcpy(state, &header, sizeof header);
}

/* NULL if state is an intact state of this FMU, else why not (for "the state is not one of
   this FMU's (...)"). Read on every use: a freed state, another FMU's or a damaged one. */
static const char *state_problem(const unsigned char *state) {
    StateHeader header;
    StateBody body;
    if (!state)
        return "no state given (NULL)";
    memcpy(&header, state, sizeof header);
    if (header.tag == FREED_STATE_TAG)
        return "it was freed by fmi2FreeFMUstate";
    if (header.tag != STATE_TAG)
        return "not an FMU state of a flexcosim native FMU, or one already freed";
    if (header.model_state_size != MODEL_STATE_SIZE
        || strncmp(header.guid, MODEL_GUID, sizeof header.guid) != 0)
        return "it is another FMU's state (its GUID or its layout differs)";
    if (header.checksum != state_checksum(state))
        return "it is damaged (its checksum does not match)";
    memcpy(&body, state + sizeof header, sizeof body);
    if (body.body_size != (int32_t)sizeof(StateBody) || body.phase < PHASE_INSTANTIATED
        || body.phase > PHASE_TERMINATED
        || (body.saved.model_started != 0) != (body.phase >= PHASE_STEP))
        return "its phase and its model do not fit";
    return NULL;
}

/* Restore a state that state_problem accepted: phase, variables, time and the model. */
static void state_restore(Instance *inst, const unsigned char *state) {
    StateBody body;
    memcpy(&body, state + sizeof(StateHeader), sizeof body);
    inst->phase = (Phase)body.phase;
    inst->saved = body.saved;
    memcpy(inst->model, state + sizeof(StateHeader) + sizeof body, MODEL_STATE_SIZE);
    inst->saved.outputs_stale = 1;
    if (inst->saved.model_started)
        model_state_restored(inst->model);
}

static fmi2Status refuse_state(Instance *inst, const char *call, const char *problem) {
    return failf(inst, "%s: the state is not one of this FMU's (%s)", call, problem);
}

/* ---- FMI functions: FMU state ----------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2GetFMUstate");
    const char *problem;
    if (!FMUstate)
        return fail(inst, "fmi2GetFMUstate: no place for the state given (NULL)");
    if (*FMUstate && (problem = state_problem(*FMUstate)) != NULL
        && strncmp(problem, "it is damaged", 13) != 0)
        return refuse_state(inst, "fmi2GetFMUstate", problem); /* not overwritten */
    unsigned char *copy = *FMUstate ? *FMUstate : malloc(STATE_SIZE);
    if (!copy)
        return fail(inst, "fmi2GetFMUstate: out of memory");
    state_capture(inst, copy);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2SetFMUstate");
    const char *problem = state_problem(FMUstate);
    if (problem)
        return refuse_state(inst, "fmi2SetFMUstate", problem);
    state_restore(inst, FMUstate);
    inst->failure.length = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2FreeFMUstate");
    const char *problem;
    if (!FMUstate || !*FMUstate)
        return fmi2OK; /* nothing to free */
    problem = state_problem(*FMUstate);
    if (problem && strncmp(problem, "it is damaged", 13) != 0)
        return refuse_state(inst, "fmi2FreeFMUstate", problem);
    *(volatile uint32_t *)*FMUstate = FREED_STATE_TAG; /* volatile: kept before free() */
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    LIVE_INSTANCE(inst, c, "fmi2SerializedFMUstateSize");
    const char *problem = state_problem(FMUstate);
    if (problem)
        return refuse_state(inst, "fmi2SerializedFMUstateSize", problem);
    if (!size)
        return fail(inst, "fmi2SerializedFMUstateSize: no place for the size given (NULL)");
    *size = STATE_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    LIVE_INSTANCE(inst, c, "fmi2SerializeFMUstate");
    const char *problem = state_problem(FMUstate);
    if (problem)
        return refuse_state(inst, "fmi2SerializeFMUstate", problem);
    if (!serializedState || size < STATE_SIZE)
        return fail(inst, "fmi2SerializeFMUstate: the buffer is smaller than fmi2SerializedFMUstateSize");
    memcpy(serializedState, FMUstate, STATE_SIZE);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    LIVE_INSTANCE(inst, c, "fmi2DeSerializeFMUstate");
    const char *problem;
    if (!serializedState || size != STATE_SIZE)
        return fail(inst, "fmi2DeSerializeFMUstate: the data is not a state of this FMU (wrong size)");
    if ((problem = state_problem((const unsigned char *)serializedState)) != NULL)
        return failf(inst, "fmi2DeSerializeFMUstate: the data is not a state of this FMU (%s)",
                     problem);
    if (!FMUstate)
        return fail(inst, "fmi2DeSerializeFMUstate: no place for the state given (NULL)");
    if (*FMUstate && (problem = state_problem(*FMUstate)) != NULL)
        return refuse_state(inst, "fmi2DeSerializeFMUstate", problem); /* not overwritten */
    unsigned char *copy = *FMUstate ? *FMUstate : malloc(STATE_SIZE);
    if (!copy)
        return fail(inst, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState, STATE_SIZE);
    *FMUstate = copy;
    return fmi2OK;
}

#ifdef MODEL_EXCHANGE
/* The Model Exchange functions use the instance and the checks above: one translation unit. */
#define FLEXCOSIM_FMI2_GLUE
#include "fmi2_model_exchange.c"
#endif
