/* The part of the compiled FMUs' glue that does not depend on the FMI version, written once.

   Included by fmi2_glue.c and fmi3_glue.c (one translation unit each), which define first:
   - GlueLogger, the host's logger type, and host_log(), which hands it one error line;
   - the names the messages use for the version's calls and types: NAME_SET_STATE,
     NAME_FREE_STATE, NAME_RESET, NAME_TERMINATE, NAME_SERIALIZED_SIZE;
   and then export the version's functions as thin wrappers over the glue_* functions here.
   The semantics mirror the pythonfmu FMUs' glue (fmus/common/fmu_glue.py, docs/hosting.md):
   - variables in arrays indexed by value reference, start values from the generated table;
   - parameters validated when initialisation ends, by the rules generated from the Python
     declarations (ranges, integrality, cross rules); a bad one is logged at error level in
     one line naming the FMU, the instance, the parameter, its value and what is allowed; a
     fixed parameter cannot be set once initialisation has ended;
   - a step must start at the FMU's own time with a step that advances it; a NaN or infinite
     input is refused there, naming the variable and the time;
   - outputs are computed lazily: setting a variable marks them stale, reading an output
     refreshes them once;
   - the whole state (the phase of the FMI state machine, variables, time, model state) is
     saved, restored and serialised; a state is checked on every use (its tag, its FMU, its
     checksum), so a freed state, another FMU's or a damaged one is refused, not restored;
   - every call checks that its instance is a live one of this FMU (NULL, freed or another
     FMU's instance: an error and a line on standard error, no crash where it can be told);
   - a setter checks every value reference first and sets nothing if one is refused.
   - an array argument given as NULL with a count above 0 is refused (an error and a line;
     NULL with a count of 0 is accepted, as the FMI reference FMUs do: nothing is read);
   Messages go to the host's logger when it gave one, logging is on and the category
   logStatusError is enabled (FMI: the FMU reports through the logger), and to standard error
   only when there is no logger to use (none given, or logging off), so that no line is lost.
   Statuses are the values FMI 2.0 and 3.0 share (OK 0, Error 3). */
#ifdef FLEXCOSIM_GLUE /* compiled on its own (a build of every file of sources/) it is empty */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#define GLUE_OK 0
#define GLUE_ERROR 3

enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_ENUMERATION };
#define MASK_REAL (1 << TYPE_REAL)
#define MASK_INTEGER (1 << TYPE_INTEGER)
#define MASK_BOOLEAN (1 << TYPE_BOOLEAN)
#define MASK_ENUMERATION (1 << TYPE_ENUMERATION)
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

/* PHASE_STEP stands for the step mode of co-simulation and for both event and continuous-time
   mode of Model Exchange (the FMUs have no discrete state and no event indicator). */
typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP, PHASE_TERMINATED } Phase;

/* The part of an instance that an FMU state holds (followed by the model's state). */
typedef struct {
    Values values;
    int model_started;
    int outputs_stale;
} Saved;

typedef struct {
    GlueLogger logger;
    void *environment;
    char name[256];
    uint32_t tag; /* INSTANCE_TAG while the instance lives, 0 once freed */
    const char *owner; /* OWNER of the library that made it: another FMU's instance differs */
    int logging_on;
    int log_errors; /* the category logStatusError is enabled (SetDebugLogging) */
    int model_exchange; /* instantiated for Model Exchange */
    Phase phase;
    Saved saved;
    void *model;
    /* The message of a step that failed half-way, "" if none: the step is refused until the
       state is set or the instance reset (not part of a state). */
    Message failure;
} Instance;

#define INSTANCE_TAG 0x464c4349u /* "FLCI" */
#define STATE_TAG 0x464c4358u /* "FLCX": an FMU state, in memory and serialised */
#define FREED_STATE_TAG 0x46524545u /* "FREE": written into a state when it is freed */

/* This library's identity (its address differs in every loaded FMU binary). */
static const char OWNER[] = MODEL_GUID;

/* A step must start at the FMU's time within this fraction of max(|t|, h) (the rounding of
   the host's time arithmetic). */
#define COMMUNICATION_POINT_TOLERANCE 1e-9

/* An FMU state, as GetFMUstate makes it and SerializeFMUstate writes it: this header, then a
   StateBody, then the model's MODEL_STATE_SIZE bytes. The header names the FMU (GUID or
   instantiation token) and its layout and checks the bytes that follow; it is checked on
   every use of the state. */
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

/* One error line: to the host's logger if it gave one and logging_on and the category allow
   it (host_log, the version's way), else to standard error (a host without a logger, or one
   that turned logging off, still gets the reason somewhere). */
static void log_error(GlueLogger logger, void *environment, const char *instance_name,
                      int logging_on, const char *line) {
    if (logger && logging_on) {
        host_log(logger, environment, instance_name, line);
        return;
    }
    fprintf(stderr, "%s\n", line);
    fflush(stderr);
}

static int fail(Instance *inst, const char *text) {
    char line[4400];
    snprintf(line, sizeof line, "%s '%s': %s", MODEL_IDENTIFIER_STRING, inst->name, text);
    log_error(inst->logger, inst->environment, inst->name, inst->logging_on && inst->log_errors,
              line);
    return GLUE_ERROR;
}

/* The instance c if it is a live instance of this FMU, else NULL after a line on standard
   error (there is no logger to use). A freed instance is told while its memory still holds
   the cleared tag (the allocator may reuse it: FMI leaves such calls undefined). */
static Instance *live_instance(void *c, const char *call) {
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
    return GLUE_ERROR

static int failf(Instance *inst, const char *format, ...) {
    Message m = {{0}, 0};
    va_list args;
    va_start(args, format);
    message_vappend(&m, format, args);
    va_end(args);
    return fail(inst, m.text);
}

/* GLUE_OK unless n values are asked with an array given as NULL (a and b: the call's arrays;
   pass the same one twice for a call with one). */
static int check_arrays(Instance *inst, const char *call, size_t n, const void *a,
                        const void *b) {
    if (n == 0 || (a && b))
        return GLUE_OK;
    return failf(inst, "%s: no array given (NULL) for %u values", call, (unsigned)n);
}

#define CHECK_ARRAYS(inst, call, n, a, b)                                                      \
    do {                                                                                       \
        int array_status = check_arrays(inst, call, n, a, b);                                  \
        if (array_status != GLUE_OK)                                                           \
            return array_status;                                                               \
    } while (0)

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
static int ensure_started(Instance *inst) {
    Message problems = {{0}, 0};
    if (inst->saved.model_started)
        return GLUE_OK;
    check_parameters(&inst->saved.values, &problems);
    if (problems.length)
        return fail(inst, problems.text);
    model_start(&inst->saved.values, inst->model);
    return GLUE_OK;
}

static int refresh_outputs(Instance *inst) {
    if (!inst->saved.model_started) { /* initialisation: outputs follow the parameters so far */
        int status = ensure_started(inst);
        if (status != GLUE_OK)
            return status;
    }
    model_compute_outputs(&inst->saved.values, inst->model);
    inst->saved.outputs_stale = 0;
    return GLUE_OK;
}

static int is_computed(int vr) {
    int causality = VARIABLES[vr].causality;
    return causality == CAUSALITY_OUTPUT || causality == CAUSALITY_CALCULATED_PARAMETER
           || causality == CAUSALITY_LOCAL;
}

/* ---- instance ------------------------------------------------------------------------------ */

/* Refuse an instantiation: one line to the logger given (if logging is on) and stderr. */
static void refuse_instantiation(GlueLogger logger, void *environment, const char *name,
                                 int logging_on, const char *problem) {
    char line[4400];
    snprintf(line, sizeof line, "%s '%s': %s", MODEL_IDENTIFIER_STRING, name, problem);
    log_error(logger, environment, name, logging_on, line);
}

/* A new instance at its start values, or NULL when out of memory. */
static Instance *glue_instantiate(const char *name, GlueLogger logger, void *environment,
                                  int logging_on, int model_exchange) {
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
    inst->logging_on = logging_on;
    inst->log_errors = 1;
    inst->model_exchange = model_exchange;
    inst->phase = PHASE_INSTANTIATED;
    set_start_values(inst);
    return inst;
}

/* A second call with the same instance is undefined in FMI: told (one line, nothing freed)
   while the freed memory still holds the cleared tag. */
static void glue_free_instance(void *c, const char *call) {
    Instance *inst = live_instance(c, call);
    if (!inst)
        return;
    *(volatile uint32_t *)&inst->tag = 0; /* volatile: a store before free() is otherwise dropped */
    free(inst->model);
    free(inst);
}

static void glue_set_debug_logging(Instance *inst, int logging_on, size_t n_categories,
                                   const char *const categories[]) {
    inst->logging_on = logging_on;
    inst->log_errors = n_categories == 0;
    for (size_t i = 0; i < n_categories && categories; i++)
        if (categories[i] && strcmp(categories[i], "logStatusError") == 0)
            inst->log_errors = 1;
}

static int glue_enter_initialization(Instance *inst, const char *call) {
    if (inst->phase != PHASE_INSTANTIATED)
        return failf(inst, "%s called twice or after initialisation", call);
    inst->phase = PHASE_INITIALIZATION;
    inst->saved.model_started = 0;
    inst->saved.outputs_stale = 1;
    return GLUE_OK;
}

static int glue_exit_initialization(Instance *inst, const char *call) {
    if (inst->phase != PHASE_INITIALIZATION)
        return failf(inst, "%s called outside initialisation mode", call);
    inst->saved.model_started = 0;
    int status = ensure_started(inst);
    if (status != GLUE_OK)
        return status;
    inst->saved.model_started = 1;
    inst->saved.outputs_stale = 1;
    inst->phase = PHASE_STEP;
    return GLUE_OK;
}

static int glue_terminate(Instance *inst) {
    inst->phase = PHASE_TERMINATED;
    return GLUE_OK;
}

static int glue_reset(Instance *inst) {
    inst->phase = PHASE_INSTANTIATED;
    inst->failure.length = 0;
    set_start_values(inst);
    memset(inst->model, 0, MODEL_STATE_SIZE);
    return GLUE_OK;
}

/* ---- getting and setting values --------------------------------------------------------- */

/* GLUE_OK if vr is a variable of one of the types in mask, else "not of type <type_name>". */
static int check_reference(Instance *inst, unsigned vr, int mask, const char *type_name) {
    if (vr < N_VARIABLES && ((1 << VARIABLES[vr].type) & mask))
        return GLUE_OK;
    return failf(inst, "Variable with valueReference=%u is not of type %s!", vr, type_name);
}

/* Outputs refreshed once if any of the value references is computed and they are stale. */
static int refresh_if_needed(Instance *inst, const unsigned vr[], size_t nvr) {
    if (!inst->saved.outputs_stale)
        return GLUE_OK;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] < N_VARIABLES && is_computed((int)vr[i]))
            return refresh_outputs(inst);
    return GLUE_OK;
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
static int check_settable(Instance *inst, unsigned vr, int mask, const char *type_name) {
    char text[32];
    int status = check_reference(inst, vr, mask, type_name);
    if (status != GLUE_OK)
        return status;
    int causality = VARIABLES[vr].causality;
    if (causality == CAUSALITY_INPUT)
        return GLUE_OK;
    if (causality == CAUSALITY_PARAMETER) {
        if (inst->phase == PHASE_INSTANTIATED || inst->phase == PHASE_INITIALIZATION
            || VARIABLES[vr].variability == VARIABILITY_TUNABLE)
            return GLUE_OK;
        return failf(inst, "parameter %s is fixed: it can be set only before initialisation ends "
                     "(value %s kept)", VARIABLES[vr].name, value_repr(inst, (int)vr, text));
    }
    return failf(inst, "Variable with valueReference=%u is not a settable %s", vr, type_name);
}

/* Every value reference settable (all or nothing: a setter checks them all first). */
static int check_all_settable(Instance *inst, const unsigned vr[], size_t nvr, int mask,
                              const char *type_name) {
    for (size_t i = 0; i < nvr; i++) {
        int status = check_settable(inst, vr[i], mask, type_name);
        if (status != GLUE_OK)
            return status;
    }
    return GLUE_OK;
}

/* Set Real (Float64) variables, all or nothing: every reference checked first. A new value of
   an input clears that input's derivatives (docs/cosimulation.md#input-derivatives). */
static int set_reals(Instance *inst, const char *call, const unsigned vr[], size_t nvr,
                     const double value[], const char *type_name) {
    CHECK_ARRAYS(inst, call, nvr, vr, value);
    int status = check_all_settable(inst, vr, nvr, MASK_REAL, type_name);
    if (status != GLUE_OK)
        return status;
    for (size_t i = 0; i < nvr; i++) {
        inst->saved.values.real[vr[i]] = value[i];
        for (int k = 0; k < MAX_INPUT_DERIVATIVE_ORDER; k++)
            inst->saved.values.input_derivative[k][vr[i]] = 0.0;
    }
    inst->saved.outputs_stale = 1;
    return GLUE_OK;
}

/* ---- the step ------------------------------------------------------------------------------ */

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

/* The value reference of the first input that is NaN or infinite, or -1. */
static int nonfinite_input(const Values *v) {
    for (int vr = 0; vr < N_VARIABLES; vr++) {
        double x = v->real[vr];
        if (VARIABLES[vr].causality == CAUSALITY_INPUT && x - x != 0.0)
            return vr;
    }
    return -1;
}

/* Advance from the communication point t by h (the version's DoStep, after its own checks). */
static int glue_do_step(Instance *inst, double t, double h) {
    Values *v = &inst->saved.values;
    char a[32], b[32];
    if (inst->model_exchange)
        return fail(inst, "doStep called on a model exchange instance");
    if (inst->phase != PHASE_STEP || !inst->saved.model_started)
        return fail(inst, inst->phase == PHASE_TERMINATED ? "doStep called after " NAME_TERMINATE
                                                          : "doStep called before initialisation ended");
    if (inst->failure.length)
        return failf(inst, "doStep refused until " NAME_SET_STATE " or " NAME_RESET ", after: %s",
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
    int bad = nonfinite_input(v);
    if (bad >= 0)
        return failf(inst, "input %s = %s is not finite at t = %s s", VARIABLES[bad].name,
                     python_repr(v->real[bad], a), python_repr(t, b));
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
    return GLUE_OK;
}

/* ---- FMU states: capture, check, restore ------------------------------------------------ */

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
        return "it was freed by " NAME_FREE_STATE;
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

static int refuse_state(Instance *inst, const char *call, const char *problem) {
    return failf(inst, "%s: the state is not one of this FMU's (%s)", call, problem);
}

static int is_damaged(const char *problem) {
    return problem && strncmp(problem, "it is damaged", 13) == 0;
}

/* Whether the host passed a state itself where the address of its state variable belongs (a
   host bug: fmusim 0.0.39 frees states so): the first bytes are then a state's tag, not a
   pointer, and reading them as one would crash. Only the tag is read (a pointer's room). */
static int passed_state_itself(void *const *fmu_state) {
    uint32_t tag;
    memcpy(&tag, fmu_state, sizeof tag);
    return tag == STATE_TAG || tag == FREED_STATE_TAG;
}

static int refuse_state_itself(Instance *inst, const char *call) {
    return failf(inst, "%s: given an FMU state where the address of the host's state variable "
                 "belongs (nothing freed or written)", call);
}

static int glue_get_state(Instance *inst, const char *call, void **fmu_state) {
    const char *problem;
    if (!fmu_state)
        return failf(inst, "%s: no place for the state given (NULL)", call);
    if (passed_state_itself(fmu_state))
        return refuse_state_itself(inst, call);
    if (*fmu_state && (problem = state_problem(*fmu_state)) != NULL && !is_damaged(problem))
        return refuse_state(inst, call, problem); /* not overwritten */
    unsigned char *copy = *fmu_state ? *fmu_state : malloc(STATE_SIZE);
    if (!copy)
        return failf(inst, "%s: out of memory", call);
    state_capture(inst, copy);
    *fmu_state = copy;
    return GLUE_OK;
}

static int glue_set_state(Instance *inst, const char *call, const void *fmu_state) {
    const char *problem = state_problem(fmu_state);
    if (problem)
        return refuse_state(inst, call, problem);
    state_restore(inst, fmu_state);
    inst->failure.length = 0;
    return GLUE_OK;
}

static int glue_free_state(Instance *inst, const char *call, void **fmu_state) {
    const char *problem;
    if (!fmu_state)
        return GLUE_OK; /* nothing to free */
    if (passed_state_itself(fmu_state))
        return refuse_state_itself(inst, call);
    if (!*fmu_state)
        return GLUE_OK;
    problem = state_problem(*fmu_state);
    if (problem && !is_damaged(problem))
        return refuse_state(inst, call, problem);
    *(volatile uint32_t *)*fmu_state = FREED_STATE_TAG; /* volatile: kept before free() */
    free(*fmu_state);
    *fmu_state = NULL;
    return GLUE_OK;
}

static int glue_serialized_size(Instance *inst, const char *call, const void *fmu_state,
                                size_t *size) {
    const char *problem = state_problem(fmu_state);
    if (problem)
        return refuse_state(inst, call, problem);
    if (!size)
        return failf(inst, "%s: no place for the size given (NULL)", call);
    *size = STATE_SIZE;
    return GLUE_OK;
}

static int glue_serialize(Instance *inst, const char *call, const void *fmu_state,
                          unsigned char *bytes, size_t size) {
    const char *problem = state_problem(fmu_state);
    if (problem)
        return refuse_state(inst, call, problem);
    if (!bytes || size < STATE_SIZE)
        return failf(inst, "%s: the buffer is smaller than " NAME_SERIALIZED_SIZE, call);
    memcpy(bytes, fmu_state, STATE_SIZE);
    return GLUE_OK;
}

static int glue_deserialize(Instance *inst, const char *call, const unsigned char *bytes,
                            size_t size, void **fmu_state) {
    const char *problem;
    if (!bytes || size != STATE_SIZE)
        return failf(inst, "%s: the data is not a state of this FMU (wrong size)", call);
    if ((problem = state_problem(bytes)) != NULL)
        return failf(inst, "%s: the data is not a state of this FMU (%s)", call, problem);
    if (!fmu_state)
        return failf(inst, "%s: no place for the state given (NULL)", call);
    if (passed_state_itself(fmu_state))
        return refuse_state_itself(inst, call);
    if (*fmu_state && (problem = state_problem(*fmu_state)) != NULL)
        return refuse_state(inst, call, problem); /* not overwritten */
    unsigned char *copy = *fmu_state ? *fmu_state : malloc(STATE_SIZE);
    if (!copy)
        return failf(inst, "%s: out of memory", call);
    memcpy(copy, bytes, STATE_SIZE);
    *fmu_state = copy;
    return GLUE_OK;
}

/* ---- Model Exchange: the checks (also answering ME calls on a co-simulation instance; a
   glue whose ME functions exist in every FMU defines GLUE_ME_CHECKS) ---- */

#if defined(MODEL_EXCHANGE) || defined(GLUE_ME_CHECKS)
/* GLUE_OK if the instance is a model exchange one and, when `started`, initialised. */
static int check_me(Instance *inst, const char *call, int started) {
    if (!inst->model_exchange)
        return failf(inst, "%s called on a co-simulation instance", call);
    if (inst->phase == PHASE_TERMINATED)
        return failf(inst, "%s called after " NAME_TERMINATE, call);
    if (started && inst->phase != PHASE_STEP)
        return failf(inst, "%s called before initialisation ended", call);
    return GLUE_OK;
}

static int check_size(Instance *inst, const char *call, size_t n, size_t expected) {
    if (n == expected)
        return GLUE_OK;
    return failf(inst, "%s: %u values given, the FMU has %u", call, (unsigned)n,
                 (unsigned)expected);
}

static int me_no_event_indicators(Instance *inst, const char *call, size_t ni) {
    int status = check_me(inst, call, 0);
    return status == GLUE_OK ? check_size(inst, call, ni, 0) : status;
}
#endif

#ifdef MODEL_EXCHANGE
/* ---- Model Exchange: the parts both versions share -------------------------------------- */

static const int STATE_VRS[N_CONTINUOUS_STATES] = {ME_STATE_VRS};
static const int DERIVATIVE_VRS[N_CONTINUOUS_STATES] = {ME_DERIVATIVE_VRS};
static const double NOMINALS[N_CONTINUOUS_STATES] = {ME_NOMINALS};

/* Refused as the co-simulation step refuses it: derivatives of a NaN or infinite input. */
static int me_check_inputs(Instance *inst, const char *call) {
    char a[32], b[32];
    int bad = nonfinite_input(&inst->saved.values);
    if (bad < 0)
        return GLUE_OK;
    return failf(inst, "%s: input %s = %s is not finite at t = %s s", call, VARIABLES[bad].name,
                 python_repr(inst->saved.values.real[bad], a),
                 python_repr(inst->saved.values.time, b));
}

/* The values of the variables vrs (states or derivatives), computed if stale; derivatives
   only of finite inputs (checked at every call: a getter may have refreshed the outputs since
   the input was set; a loop over the variables, beside the model's right-hand side). */
static int me_get_computed(Instance *inst, const char *call, const int *vrs, double *out,
                           size_t n) {
    int status = check_me(inst, call, 0);
    if (status == GLUE_OK)
        status = check_size(inst, call, n, N_CONTINUOUS_STATES);
    if (status == GLUE_OK)
        status = check_arrays(inst, call, n, out, out);
    if (status == GLUE_OK && inst->phase == PHASE_INSTANTIATED)
        status = failf(inst, "%s called before initialisation started", call);
    if (status == GLUE_OK && vrs == DERIVATIVE_VRS)
        status = me_check_inputs(inst, call);
    if (status == GLUE_OK && inst->saved.outputs_stale)
        status = refresh_outputs(inst);
    for (size_t i = 0; i < n && status == GLUE_OK; i++)
        out[i] = inst->saved.values.real[vrs[i]];
    return status;
}

static int me_set_time(Instance *inst, const char *call, double time) {
    char text[32];
    int status = check_me(inst, call, 0);
    if (status != GLUE_OK)
        return status;
    if (!isfinite(time))
        return failf(inst, "%s: time %s is not finite", call, python_repr(time, text));
    inst->saved.values.time = time;
    inst->saved.outputs_stale = 1;
    return GLUE_OK;
}

static int me_set_states(Instance *inst, const char *call, const double x[], size_t nx) {
    char a[32], b[32];
    int status = check_me(inst, call, 1);
    if (status == GLUE_OK)
        status = check_size(inst, call, nx, N_CONTINUOUS_STATES);
    if (status == GLUE_OK)
        status = check_arrays(inst, call, nx, x, x);
    if (status != GLUE_OK)
        return status;
    for (size_t i = 0; i < nx; i++) /* all or nothing */
        if (!isfinite(x[i]))
            return failf(inst, "%s: state %s = %s is not finite at t = %s s", call,
                         VARIABLES[STATE_VRS[i]].name, python_repr(x[i], a),
                         python_repr(inst->saved.values.time, b));
    model_set_continuous_states(inst->model, x);
    inst->saved.outputs_stale = 1;
    return GLUE_OK;
}

static int me_nominals(Instance *inst, const char *call, double x_nominal[], size_t nx) {
    int status = check_me(inst, call, 0);
    if (status == GLUE_OK)
        status = check_size(inst, call, nx, N_CONTINUOUS_STATES);
    if (status == GLUE_OK)
        status = check_arrays(inst, call, nx, x_nominal, x_nominal);
    for (size_t i = 0; i < nx && status == GLUE_OK; i++)
        x_nominal[i] = NOMINALS[i];
    return status;
}
#endif
#endif /* FLEXCOSIM_GLUE */
