/* The compiled stepping core of the flexcosim master: the hot loop of
 * flexcosim/master/stepping.py (doStep calls, the exchange's value moves and FMI reads and
 * writes, the recorded rows and their finiteness check) over a chunk of base steps, with
 * the same operations in the same order, so that results are bit-identical to the Python
 * loop. Compile with -ffp-contract=off (no fused multiply-add: t0 + k h must round as in
 * Python). FMPy loads, instantiates and initialises the FMUs; flexcosim/master/compiled_core.py builds
 * the plan below from the master's wiring and schedule and calls fc_run once per chunk.
 * See docs/cosimulation.md.
 */
#include <math.h>
#include <stddef.h>
#include "fmi2FunctionTypes.h"

/* The master's input extrapolation of one instance (flexcosim/master/extrapolation.py, the same
   operations in the same order): the last order + 1 exchanged input vectors, newest first,
   the mean over the coming step of the polynomial through them (set after the reads, for the
   step) and its value at the end of the step it served (Jacobi, before the reads). */
#define FC_MAX_POINTS 3
typedef struct {
    int order;                 /* K = 1 or 2 */
    int count;                 /* points held, at most order + 1 */
    double step, stop;         /* the macro step and the run's end */
    double times[FC_MAX_POINTS];
    double *values;            /* FC_MAX_POINTS rows of n_inputs: the raw exchanged values */
    double *scratch;           /* n_inputs: the extrapolated values, set instead of the raw */
} fc_extrapolator;

typedef struct {
    fmi2Component component;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    const fmi2ValueReference *input_refs;
    size_t n_inputs;
    const fmi2Real *input_values;
    const fmi2ValueReference *output_refs;
    size_t n_outputs;
    fmi2Real *output_values;
    long long multiple;
    double time;               /* the end of the instance's last step */
    fc_extrapolator *extrapolator; /* NULL: the inputs are held as exchanged */
} fc_instance;

enum { FC_GET = 0, FC_SET = 1, FC_MOVE = 2, FC_RECORD = 3, FC_SERVE = 4, FC_PREDICT = 5 };

typedef struct {
    int kind;
    int instance;                      /* every kind but FC_MOVE */
    const fmi2ValueReference *refs;    /* FC_GET */
    size_t n;
    fmi2Real *values;                  /* FC_GET: into; FC_MOVE: from values[index] */
    size_t index;
    fmi2Real *target;                  /* FC_MOVE: to target[target_index] */
    size_t target_index;
} fc_op;

typedef struct {
    const fc_op *ops;
    size_t n_ops;
    const int *reread;                 /* instances read in full on recorded steps */
    size_t n_reread;
} fc_exchange;

typedef struct {
    fc_instance *instances;
    long long n_rates;                 /* multi-rate instances: bit i of a pattern is rate i */
    const long long *rate_multiples;   /* the multiple (> 1) of each */
    const int *stepping;               /* per pattern of instances at a point: those instances */
    const size_t *stepping_start;      /* 2^n_rates + 1 offsets into stepping */
    const fc_exchange *after;          /* per pattern of the next point */
    const fc_exchange *final;
    const fmi2Real *const *columns;    /* the recorded values, in column order */
    size_t n_columns;
    double t0, h, t_stop;
    long long n_points, sample_every;
} fc_plan;

enum { FC_OK = 0, FC_DO_STEP = 1, FC_GET_REAL = 2, FC_SET_REAL = 3, FC_OUTPUT_CHECK = 4 };

typedef struct {
    int call;               /* FC_OK or the call that failed */
    int instance;           /* the failing instance, or the failing column for FC_OUTPUT_CHECK */
    int status;             /* the FMI status returned */
    double time;            /* the time of the failure, as the Python loop reports it */
    long long steps_done;   /* base steps completed with their exchange and sample */
    long long rows;         /* rows written into the row buffer */
} fc_outcome;

/* mean_weights: the weights of the points' values in the mean over [start, end] of the
   polynomial through them (two-point Gauss-Legendre, exact to degree 3). */
static void mean_weights(const double *times, int n, double start, double end, double *weights)
{
    double nodes[2], node_weights[2];
    int n_nodes = 2;
    if (end <= start) {
        nodes[0] = start;
        node_weights[0] = 1.0;
        n_nodes = 1;
    } else {
        double mid = 0.5 * (start + end), half = 0.5 * (end - start);
        double offset = half / pow(3.0, 0.5);
        nodes[0] = mid - offset;
        nodes[1] = mid + offset;
        node_weights[0] = node_weights[1] = 0.5;
    }
    for (int i = 0; i < n; i++) {
        double total = 0.0;
        for (int q = 0; q < n_nodes; q++) {
            double basis = 1.0;
            for (int j = 0; j < n; j++)
                if (j != i)
                    basis *= (nodes[q] - times[j]) / (times[i] - times[j]);
            total += node_weights[q] * basis;
        }
        weights[i] = total;
    }
}

/* Extrapolator.record: keep the raw inputs at the instance's time (a second record at the
   same point replaces the first). */
static void record(fc_instance *in)
{
    fc_extrapolator *x = in->extrapolator;
    size_t n = in->n_inputs;
    if (!(x->count && x->times[0] == in->time)) {
        int keep = x->count < x->order + 1 ? x->count : x->order;
        for (int p = keep; p > 0; p--) {
            x->times[p] = x->times[p - 1];
            for (size_t i = 0; i < n; i++)
                x->values[(size_t)p * n + i] = x->values[(size_t)(p - 1) * n + i];
        }
        x->count = keep + 1;
    }
    x->times[0] = in->time;
    for (size_t i = 0; i < n; i++)
        x->values[i] = in->input_values[i];
}

/* Extrapolator._combined: the mean over [start, end] (the value at start if end == start)
   of the polynomial through the recorded points, into x->scratch. */
static const double *combined(fc_instance *in, double start, double end)
{
    fc_extrapolator *x = in->extrapolator;
    size_t n = in->n_inputs;
    double weights[FC_MAX_POINTS];
    mean_weights(x->times, x->count, start, end, weights);
    for (size_t i = 0; i < n; i++) {
        double total = 0.0;
        for (int p = 0; p < x->count; p++)
            total += weights[p] * x->values[(size_t)p * n + i];
        x->scratch[i] = total;
    }
    return x->scratch;
}

/* The values an op sets: the exchanged ones (FC_SET, recorded first by an extrapolator), the
   means over the coming step (FC_SERVE) or the value at the instance's time (FC_PREDICT, once
   a point exists; NULL: nothing to set). */
static const double *values_to_set(fc_instance *in, int kind)
{
    fc_extrapolator *x = in->extrapolator;
    if (kind == FC_SERVE) {
        double end = in->time + x->step < x->stop ? in->time + x->step : x->stop;
        return combined(in, in->time, end);
    }
    if (kind == FC_PREDICT)
        return x->count ? combined(in, in->time, in->time) : NULL;
    if (x)
        record(in);
    return in->input_values;
}

static int get_real(fc_instance *in, const fmi2ValueReference *refs, size_t n, fmi2Real *values)
{
    return n ? in->get_real(in->component, refs, n, values) : fmi2OK;
}

static int exchange(const fc_plan *plan, const fc_exchange *x, fc_outcome *out)
{
    for (size_t i = 0; i < x->n_ops; i++) {
        const fc_op *op = &x->ops[i];
        fc_instance *in = &plan->instances[op->instance];
        int status = fmi2OK;
        if (op->kind == FC_MOVE) {
            op->target[op->target_index] = op->values[op->index];
        } else if (op->kind == FC_GET) {
            if ((status = get_real(in, op->refs, op->n, op->values)) != fmi2OK)
                out->call = FC_GET_REAL;
        } else if (op->kind == FC_RECORD) {
            record(in);
        } else if (in->n_inputs) {
            const double *values = values_to_set(in, op->kind);
            if (values && (status = in->set_real(in->component, in->input_refs, in->n_inputs,
                                                 values)) != fmi2OK)
                out->call = FC_SET_REAL;
        }
        if (status != fmi2OK) {
            out->instance = op->instance;
            out->status = status;
            out->time = in->time;
            return 1;
        }
    }
    return 0;
}

static int sample(const fc_plan *plan, const fc_exchange *x, double time, double *row,
                  fc_outcome *out)
{
    for (size_t i = 0; i < x->n_reread; i++) {
        fc_instance *in = &plan->instances[x->reread[i]];
        int status = get_real(in, in->output_refs, in->n_outputs, in->output_values);
        if (status != fmi2OK) {
            out->call = FC_GET_REAL;
            out->instance = x->reread[i];
            out->status = status;
            out->time = in->time;
            return 1;
        }
    }
    for (size_t c = 0; c < plan->n_columns; c++) {
        double value = *plan->columns[c];
        if (value - value != 0.0) {  /* a NaN or an infinity */
            out->call = FC_OUTPUT_CHECK;
            out->instance = (int)c;
            out->time = time;
            return 1;
        }
        row[1 + c] = value;
    }
    row[0] = time;
    return 0;
}

/* The pattern of instances at the point k: bit i set when rate i's multiple divides k
 * (computed, not tabled: the multiples' least common multiple may be huge). */
static long long pattern_at(const fc_plan *plan, long long k)
{
    long long mask = 0;
    for (long long i = 0; i < plan->n_rates; i++)
        if (k % plan->rate_multiples[i] == 0)
            mask |= 1LL << i;
    return mask;
}

/* The sizes of the structures core.py mirrors with ctypes, checked when it loads the core. */
void fc_struct_sizes(size_t *sizes)
{
    sizes[0] = sizeof(fc_instance);
    sizes[1] = sizeof(fc_op);
    sizes[2] = sizeof(fc_exchange);
    sizes[3] = sizeof(fc_plan);
    sizes[4] = sizeof(fc_outcome);
    sizes[5] = sizeof(fc_extrapolator);
}

/* Steps k_begin .. k_end - 1; rows (room for k_end - k_begin rows) gets the recorded ones. */
int fc_run(const fc_plan *plan, long long k_begin, long long k_end, double *rows, fc_outcome *out)
{
    const double t0 = plan->t0, h = plan->h, t_stop = plan->t_stop;
    const long long n_points = plan->n_points;
    const size_t width = plan->n_columns + 1;
    out->call = FC_OK;
    out->rows = 0;
    for (long long k = k_begin; k < k_end; k++) {
        out->steps_done = k;
        double t = t0 + (double)k * h;
        long long k_next = k + 1;
        int last = k_next == n_points;
        double end = last ? t_stop : t0 + (double)k_next * h;
        long long phase = pattern_at(plan, k);
        for (size_t j = plan->stepping_start[phase]; j < plan->stepping_start[phase + 1]; j++) {
            fc_instance *in = &plan->instances[plan->stepping[j]];
            long long m = in->multiple;
            double own_end = m == 1 ? end : (k + m >= n_points ? t_stop : t0 + (double)(k + m) * h);
            int status = in->do_step(in->component, t, own_end - t, fmi2True);
            if (status != fmi2OK) {
                out->call = FC_DO_STEP;
                out->instance = plan->stepping[j];
                out->status = status;
                out->time = t;
                return 1;
            }
            in->time = own_end;
        }
        const fc_exchange *x = last ? plan->final : &plan->after[pattern_at(plan, k_next)];
        if (exchange(plan, x, out))
            return 1;
        if (k_next % plan->sample_every == 0 || last) {
            if (sample(plan, x, end, rows + out->rows * width, out))
                return 1;
            out->rows++;
        }
    }
    out->steps_done = k_end;
    return 0;
}
