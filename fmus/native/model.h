/* What a model file gives the shared FMI glue, and what the glue gives the model files.

   Each compiled flexcosim FMU is one model file (plant.c, controller.c, reference.c) plus the
   glue written once (fmi2_glue.c), in the style of the Reference-FMUs. model_config.h is
   generated at build time from the pythonfmu FMU's modelDescription.xml: the value references
   (VR_<name>), the number of variables and the model identifier, so that no variable is
   declared twice. Variables live in two arrays indexed by value reference: real[] for Real,
   integer[] for Integer, Enumeration and Boolean. The model's own state is a plain struct of
   MODEL_STATE_SIZE bytes without pointers: the glue copies it for fmi2GetFMUstate and
   serialises it as bytes. The semantics mirror fmus/common/fmu_glue.py (docs/hosting.md). */
#ifndef FLEXCOSIM_MODEL_H
#define FLEXCOSIM_MODEL_H

#include <stddef.h>

#include "model_config.h"

/* The highest order of input derivative fmi2SetRealInputDerivatives takes (docs/cosimulation.md). */
#define MAX_INPUT_DERIVATIVE_ORDER 2

typedef struct {
    double real[N_VARIABLES];
    int integer[N_VARIABLES];
    double time; /* the instance's time: setupExperiment's start, then t + h after each step */
    /* The inputs' time derivatives of order 1 and 2 at the communication point, for the next
       step (fmi2SetRealInputDerivatives; only if CAN_INTERPOLATE_INPUTS). A doStep moves the
       inputs along them; setting an input's value clears its own. input_derivatives_set is 0
       until a host sets one, so a model keeps its held-input operations (bit for bit). */
    double input_derivative[MAX_INPUT_DERIVATIVE_ORDER][N_VARIABLES];
    int input_derivatives_set;
} Values;

/* The input vr at time + s within a step: its value plus the Taylor polynomial of the
   derivatives the host set (the value itself when none are set). */
static inline double input_at(const Values *v, int vr, double s) {
    if (!v->input_derivatives_set)
        return v->real[vr];
    return v->real[vr] + s * (v->input_derivative[0][vr] + 0.5 * s * v->input_derivative[1][vr]);
}

/* A "; "-joined line of problems, or the message of a failed step. */
typedef struct {
    char text[4096];
    size_t length;
} Message;

/* ---- provided by each model file ---- */
extern const size_t MODEL_STATE_SIZE;

/* Whether the cross-parameter rule reported on parameter first_vr holds for the parameter
   values numbers[vr] (1 or 0; -1: no such rule). The rules' parameters, order and sentences
   are generated into model_config.h (CROSS_RULES); the predicates are the model's. */
int model_cross_rule_holds(int first_vr, const double *numbers);

/* Build the model and its initial state from valid parameters (and the current inputs). */
void model_start(const Values *v, void *state);

/* Every output and calculated parameter for the current state and inputs, into v->real. */
void model_compute_outputs(Values *v, void *state);

/* Advance the state from time to time + step; 0 on success, else the reason in *error. */
int model_advance(const Values *v, void *state, double time, double step, Message *error);

/* The order-th time derivative (1 or 2) of output vr at the current communication point, after
   model_compute_outputs; 0 on success, else -1 with what is known in *error (the glue answers
   fmi2GetRealOutputDerivatives with it; only called if MAX_OUTPUT_DERIVATIVE_ORDER > 0). */
int model_output_derivative(const Values *v, void *state, int vr, int order, double *value,
                            Message *error);

/* Called after the glue restored a saved state (drops what depends on object identity). */
void model_state_restored(void *state);

#ifdef MODEL_EXCHANGE
/* Model Exchange (fmi2_model_exchange.c): set the continuous states from the host's vector of
   N_CONTINUOUS_STATES values, in the order of ME_STATE_VRS. The states and their derivatives
   are read from the variables model_compute_outputs writes (ME_STATE_VRS, ME_DERIVATIVE_VRS). */
void model_set_continuous_states(void *state, const double *x);
#endif

/* ---- provided by the glue ---- */

/* Append printf-formatted text; message_problem() first adds "; " if text is not empty. */
void message_append(Message *m, const char *format, ...);
void message_problem(Message *m, const char *format, ...);

/* Python's repr() of a float ("1.0", "1e-05", "nan", "-inf"), into buffer (>= 32 chars). */
const char *python_repr(double x, char *buffer);

#endif
