/* The adaptive macro step in C: the loop of flexcosim/master/adaptive.py (AdaptiveLoop with
 * the prediction estimate, held inputs, every component stepping every macro step, rollback)
 * with the same operations in the same order, so that its rows and step log are the Python
 * loop's to the bit. It builds on the fixed-step core's exchange (compiled_core.c, included):
 * flexcosim/master/compiled_adaptive.py builds the plan and calls fa_run once per chunk of
 * accepted steps. Compile with -ffp-contract=off. See docs/cosimulation.md.
 */
#include "compiled_core.c"

typedef struct {
    const fc_plan *plan;               /* the instances, the exchange (plan->final), the columns */
    size_t n_instances;
    fmi2GetFMUstateTYPE **get_state;   /* per instance */
    fmi2SetFMUstateTYPE **set_state;
    fmi2FMUstate *states;              /* per instance: the state saved before each attempt */
    double *saved;                     /* per instance: its inputs, then its outputs */
    double *saved_times;               /* per instance */
    double *const *inputs;             /* the inputs the estimate is on */
    size_t n_inputs;
    double *held;                      /* n_inputs: their values at the step's start */
    double rtol, atol, min_step, max_step, weight_step, t_stop, integrations;
    double safety, min_factor, max_factor, k;
    long long max_forced;
    /* carried between chunks */
    double t, h, err_prev;
    int has_prev, grow;
    long long forced_in_a_row;
} fa_plan;

enum { FA_GET_STATE = 5, FA_SET_STATE = 6, FA_MIN_STEP = 7 };

typedef struct {
    fc_outcome core;       /* call, instance, status, time of a failure; rows written */
    long long attempts;    /* attempts logged (start, end, error, accepted: 4 doubles each) */
    long long do_steps, rollbacks, forced;
    double error;          /* FA_MIN_STEP: the scaled error of the last forced step */
} fa_outcome;

void fa_struct_sizes(size_t *sizes)
{
    sizes[0] = sizeof(fa_plan);
    sizes[1] = sizeof(fa_outcome);
}

static int fail(fa_outcome *out, int call, int instance, int status, double time)
{
    out->core.call = call;
    out->core.instance = instance;
    out->core.status = status;
    out->core.time = time;
    return 1;
}

/* _Snapshot.take (restore = 0) and .restore (1): every FMU's state, the master's input and
   output arrays and the instances' times. */
static int snapshot(fa_plan *a, int restore, fa_outcome *out)
{
    double *saved = a->saved;
    for (size_t i = 0; i < a->n_instances; i++) {
        fc_instance *in = &a->plan->instances[i];
        double *inputs = (double *)in->input_values;
        int status = restore ? a->set_state[i](in->component, a->states[i])
                             : a->get_state[i](in->component, &a->states[i]);
        if (status != fmi2OK)
            return fail(out, restore ? FA_SET_STATE : FA_GET_STATE, (int)i, status, in->time);
        for (size_t j = 0; j < in->n_inputs; j++) {
            if (restore)
                inputs[j] = saved[j];
            else
                saved[j] = inputs[j];
        }
        saved += in->n_inputs;
        for (size_t j = 0; j < in->n_outputs; j++) {
            if (restore)
                in->output_values[j] = saved[j];
            else
                saved[j] = in->output_values[j];
        }
        saved += in->n_outputs;
        if (restore)
            in->time = a->saved_times[i];
        else
            a->saved_times[i] = in->time;
    }
    return 0;
}

/* AdaptiveLoop.advance for single-rate components: step every instance, exchange, re-read. */
static int advance(fa_plan *a, double t, double t_end, fa_outcome *out)
{
    const fc_plan *plan = a->plan;
    for (size_t i = 0; i < a->n_instances; i++) {
        fc_instance *in = &plan->instances[i];
        int status = in->do_step(in->component, t, t_end - t, fmi2True);
        out->do_steps++;
        if (status != fmi2OK)
            return fail(out, FC_DO_STEP, (int)i, status, t);
        in->time = t_end;
    }
    const fc_exchange *x = plan->final;
    if (exchange(plan, x, &out->core))
        return 1;
    for (size_t i = 0; i < x->n_reread; i++) {
        fc_instance *in = &plan->instances[x->reread[i]];
        int status = get_real(in, in->output_refs, in->n_outputs, in->output_values);
        if (status != fmi2OK)
            return fail(out, FC_GET_REAL, x->reread[i], status, in->time);
    }
    return 0;
}

/* step_control.prediction_error with the hold's prediction (the values at the step's start). */
static double prediction_error(const fa_plan *a, double weight)
{
    double worst = 0.0;
    for (size_t i = 0; i < a->n_inputs; i++) {
        double p = 0.0 + 1.0 * a->held[i], d = *a->inputs[i];
        double ratio = weight * fabs(p - d) / (a->atol + a->rtol * fabs(d));
        if (ratio > worst || ratio != ratio)
            worst = ratio == ratio ? ratio : INFINITY;
    }
    return worst;
}

static double clamp(double value, double low, double high)
{
    value = low > value ? low : value;     /* Python's max(value, low) */
    return high < value ? high : value;    /* min(value, high) */
}

/* PIController.accepted and .rejected */
static double accepted_step(const fa_plan *a, double h, double err)
{
    double k_i = 0.3 / a->k, k_p = 0.4 / a->k, factor;
    if (err <= 0.0) {
        factor = a->max_factor;
    } else {
        factor = a->safety * pow(err, -(k_i + k_p));
        if (a->has_prev && a->err_prev > 0.0)
            factor *= pow(a->err_prev, k_p);
    }
    factor = clamp(factor, a->min_factor, a->max_factor);
    if (!a->grow)
        factor = 1.0 < factor ? 1.0 : factor;
    return h * factor;
}

static double rejected_step(const fa_plan *a, double h, double err)
{
    double factor = isfinite(err) ? a->safety * pow(err, -1.0 / a->k) : a->min_factor;
    return h * clamp(factor, a->min_factor, 1.0);
}

/* The recorded row at time t (finiteness checked), as the master's observers take it. */
static int record_row(const fa_plan *a, double t, double *row, fa_outcome *out)
{
    const fc_plan *plan = a->plan;
    for (size_t c = 0; c < plan->n_columns; c++) {
        double value = *plan->columns[c];
        if (value - value != 0.0)
            return fail(out, FC_OUTPUT_CHECK, (int)c, 0, t);
        row[1 + c] = value;
    }
    row[0] = t;
    return 0;
}

static void log_attempt(double *log, fa_outcome *out, double t, double t_end, double err,
                        int ok)
{
    double *entry = log + 4 * out->attempts++;
    entry[0] = t;
    entry[1] = t_end;
    entry[2] = err;
    entry[3] = ok;
}

/* AdaptiveLoop._adaptive_step, repeated: at most max_accepted accepted steps and
   max_attempts attempts (rows and log have room for them), until the stop time. */
int fa_run(fa_plan *a, long long max_accepted, long long max_attempts, double *rows,
           double *log, fa_outcome *out)
{
    const size_t width = a->plan->n_columns + 1;
    out->core.call = FC_OK;
    out->core.rows = 0;
    out->attempts = 0;
    while (a->t < a->t_stop && out->core.rows < max_accepted && out->attempts < max_attempts) {
        double t = a->t, h = a->h;
        double t_end = t + h;
        if (t_end >= a->t_stop - a->min_step)
            t_end = a->t_stop;
        double length = t_end - t;
        if (snapshot(a, 0, out))
            return 1;
        for (size_t i = 0; i < a->n_inputs; i++)
            a->held[i] = *a->inputs[i];
        if (advance(a, t, t_end, out))
            return 1;
        double err = prediction_error(a, pow(length / a->weight_step, a->integrations));
        int forced = err > 1.0 && (h < length ? h : length) <= a->min_step * (1 + 1e-9);
        a->forced_in_a_row = forced ? a->forced_in_a_row + 1 : 0;
        if (a->forced_in_a_row >= a->max_forced) {
            out->error = err;
            return fail(out, FA_MIN_STEP, 0, 0, t);
        }
        if (err <= 1.0 || forced) {
            out->forced += forced;
            log_attempt(log, out, t, t_end, err, 1);
            if (record_row(a, t_end, rows + out->core.rows * width, out))
                return 1;
            out->core.rows++;
            double h_next = err <= 1.0 ? accepted_step(a, length, err) : rejected_step(a, length, err);
            a->h = clamp(h_next, a->min_step, a->max_step);
            a->err_prev = err > 1e-10 ? err : 1e-10;   /* Python's max(err, 1e-10) */
            a->has_prev = 1;
            a->grow = err <= 1.0;
            a->t = t_end;
            continue;
        }
        log_attempt(log, out, t, t_end, err, 0);
        if (snapshot(a, 1, out))
            return 1;
        out->rollbacks++;
        double retry = rejected_step(a, length, err);
        a->h = a->min_step > retry ? a->min_step : retry;   /* max(retry, min_step) */
        a->grow = 0;
    }
    return 0;
}
