/* ReferenceGenerator: r(t), r'(t), r''(t), the operations of
   fmus/reference/reference_trajectories.py in the same order (docs/model.md). */
#include <math.h>

#include "model.h"

typedef struct {
    int unused; /* the outputs are functions of the time the glue keeps */
} ReferenceState;

const size_t MODEL_STATE_SIZE = sizeof(ReferenceState);

/* The cross rule of reference_trajectories.RULES (a sine keeps r'' finite), translated from
   its Python expression. */
int model_cross_rule_holds(int first_vr, const double *numbers) {
    return generated_cross_rule_holds(first_vr, numbers);
}

void model_start(const Values *v, void *state) {
    (void)v;
    (void)state;
}

void model_compute_outputs(Values *v, void *state) {
    (void)state;
    double *x = v->real;
    double t = v->time, offset = x[VR_offset], amplitude = x[VR_amplitude];
    double r = offset, dr = 0.0, ddr = 0.0;
    if (v->integer[VR_shape] == 1) {
        double omega = x[VR_omega];
        double angle = omega * t + x[VR_phase];
        double s = sin(angle), c = cos(angle);
        r = offset + amplitude * s;
        dr = amplitude * omega * c;
        ddr = -amplitude * omega * omega * s;
    } else if (v->integer[VR_shape] == 2) {
        double duration = x[VR_duration];
        double tau = (t - x[VR_t_start]) / duration;
        if (tau <= 0.0) {
            r = offset;
        } else if (tau >= 1.0) {
            r = offset + amplitude;
        } else {
            double s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
            double ds = 30.0 * tau * tau * pow(1.0 - tau, 2.0);
            double dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
            r = offset + amplitude * s;
            dr = amplitude * ds / duration;
            ddr = amplitude * dds / (duration * duration);
        }
    }
    x[VR_r] = r;
    x[VR_dr] = dr;
    x[VR_ddr] = ddr;
}

int model_advance(const Values *v, void *state, double time, double step, Message *error) {
    (void)v;
    (void)state;
    (void)time;
    (void)step;
    (void)error;
    return 0;
}

void model_state_restored(void *state) { (void)state; }
