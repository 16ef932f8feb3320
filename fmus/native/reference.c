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

/* r, r', r'' of the quintic move from offset by amplitude at tau in (0, 1) (_quintic). */
static void quintic(double offset, double amplitude, double duration, double tau, double *r,
                    double *dr, double *ddr) {
    double s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
    double ds = 30.0 * tau * tau * pow(1.0 - tau, 2.0);
    double dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
    *r = offset + amplitude * s;
    *dr = amplitude * ds / duration;
    *ddr = amplitude * dds / (duration * duration);
}

/* Where a pick-and-place cycle is at time t (pick_and_place): the start and size of the
   current move and its tau (>= 1: resting after it); 0 before t_start. */
static int pick_and_place_phase(const double *x, double t, double *start, double *size,
                                double *tau) {
    double elapsed = t - x[VR_t_start];
    if (elapsed <= 0.0)
        return 0;
    double duration = x[VR_duration], cycle = duration + x[VR_dwell];
    double k = floor(elapsed / cycle);
    double into = elapsed - k * cycle;
    int even = fmod(k, 2.0) == 0.0;
    *start = even ? x[VR_offset] : x[VR_offset] + x[VR_amplitude];
    *size = even ? x[VR_amplitude] : -x[VR_amplitude];
    *tau = into / duration;
    return 1;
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
            quintic(offset, amplitude, duration, tau, &r, &dr, &ddr);
        }
    } else if (v->integer[VR_shape] == 4) {
        double start, size, tau;
        if (pick_and_place_phase(x, t, &start, &size, &tau)) {
            if (tau >= 1.0)
                r = start + size;
            else
                quintic(start, size, x[VR_duration], tau, &r, &dr, &ddr);
        }
    }
    x[VR_r] = r;
    x[VR_dr] = dr;
    x[VR_ddr] = ddr;
}

/* The k-th derivative of r (k = 3, 4) at the instance's time, as model_compute_outputs
   differentiates the shape once more (the sine's and the quintic smoothstep's closed forms, per move of a
   pick-and-place cycle). */
static double higher_derivative(const Values *v, int k) {
    const double *x = v->real;
    double amplitude = x[VR_amplitude];
    if (v->integer[VR_shape] == 1) {
        double omega = x[VR_omega], angle = omega * v->time + x[VR_phase];
        double power = pow(omega, (double)k);
        return k == 3 ? -amplitude * power * cos(angle) : amplitude * power * sin(angle);
    }
    double duration = x[VR_duration], tau = (v->time - x[VR_t_start]) / duration, start;
    if (v->integer[VR_shape] == 4 && !pick_and_place_phase(x, v->time, &start, &amplitude, &tau))
        return 0.0;
    if (v->integer[VR_shape] == 2 || v->integer[VR_shape] == 4) {
        if (tau <= 0.0 || tau >= 1.0)
            return 0.0;
        double ds = k == 3 ? 60.0 - 360.0 * tau + 360.0 * tau * tau : -360.0 + 720.0 * tau;
        return amplitude * ds / pow(duration, (double)k);
    }
    return 0.0;
}

/* r, dr and ddr are the 0th, 1st and 2nd derivatives of r: order n of each is known. */
int model_output_derivative(const Values *v, void *state, int vr, int order, double *value,
                            Message *error) {
    (void)state;
    int base = vr == VR_r ? 0 : vr == VR_dr ? 1 : vr == VR_ddr ? 2 : -1;
    if (base < 0) {
        message_append(error, "known: r, dr and ddr");
        return -1;
    }
    int k = base + order;
    *value = k == 1 ? v->real[VR_dr] : k == 2 ? v->real[VR_ddr] : higher_derivative(v, k);
    return 0;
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
