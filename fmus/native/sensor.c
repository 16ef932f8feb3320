/* SensorModel: encoder, bias, seeded noise and delay of the hub angle, and the first-order
   torque lag, the operations of fmus/sensor/sensor_model.py in the same order (docs/fmus.md,
   "SensorModel"). The generator is splitmix64 on uint64_t (arithmetic modulo 2^64, as the
   Python module masks it) with Box-Muller through libm's log, cos and sqrt: the same numbers,
   bit for bit. */
#include <math.h>
#include <stdint.h>

#include "model.h"

/* sensor_model.DELAY_MAX, TWO_PI and UNIT_53, generated into model_config.h */
#define DELAY_SLOTS ((int)SENSOR_DELAY_MAX)
#define TWO_PI SENSOR_TWO_PI
#define UNIT_53 SENSOR_UNIT_53

typedef struct {
    double ring[DELAY_SLOTS]; /* the last delay_samples samples */
    double tau_out;           /* the lag's torque */
    uint64_t generator;       /* splitmix64's state */
    int next;                 /* the slot the next sample goes to */
    int filled;               /* samples held, at most delay_samples */
} SensorState;

const size_t MODEL_STATE_SIZE = sizeof(SensorState);

int model_cross_rule_holds(int first_vr, const double *numbers) {
    return generated_cross_rule_holds(first_vr, numbers);
}

static uint64_t splitmix64(uint64_t *state) {
    uint64_t z = (*state += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

/* sensor_model.normal_draw: a standard normal number, the state moved on by two draws. */
static double normal_draw(uint64_t *state) {
    uint64_t z1 = splitmix64(state);
    uint64_t z2 = splitmix64(state);
    double u1 = (double)((z1 >> 11) + 1) * UNIT_53;
    double u2 = (double)(z2 >> 11) * UNIT_53;
    return sqrt(-2.0 * log(u1)) * cos(TWO_PI * u2);
}

void model_start(const Values *v, void *state) {
    SensorState *s = state;
    for (int i = 0; i < DELAY_SLOTS; i++)
        s->ring[i] = 0.0;
    s->tau_out = 0.0;
    s->generator = (uint64_t)v->integer[VR_seed];
    s->next = 0;
    s->filled = 0;
}

/* sensor_model.measured of this communication point's sample (its noise drawn, not consumed). */
static double sample(const Values *v, const SensorState *s) {
    const double *x = v->real;
    double value = x[VR_theta];
    int counts = v->integer[VR_counts_per_revolution];
    if (counts != 0) {
        double resolution = TWO_PI / (double)counts;
        value = floor(value / resolution + 0.5) * resolution;
    }
    if (x[VR_bias] != 0.0)
        value = value + x[VR_bias];
    if (x[VR_noise_std] != 0.0) {
        uint64_t peek = s->generator;
        value = value + x[VR_noise_std] * normal_draw(&peek);
    }
    return value;
}

/* sensor_model.DelayLine.output */
static double delayed(const Values *v, const SensorState *s, double current) {
    int delay = v->integer[VR_delay_samples];
    if (delay == 0 || s->filled == 0)
        return current;
    return s->filled < delay ? s->ring[0] : s->ring[s->next];
}

void model_compute_outputs(Values *v, void *state) {
    SensorState *s = state;
    v->real[VR_y_measured] = delayed(v, s, sample(v, s));
    v->real[VR_tau_commanded] = v->real[VR_torque_time_constant] == 0.0 ? v->real[VR_u] : s->tau_out;
}

int model_output_derivative(const Values *v, void *state, int vr, int order, double *value,
                            Message *error) {
    (void)v;
    (void)state;
    (void)vr;
    (void)order;
    (void)value;
    message_append(error, "the sensor's outputs have no derivatives (maxOutputDerivativeOrder 0)");
    return -1;
}

int model_advance(const Values *v, void *state, double time, double step, Message *error) {
    SensorState *s = state;
    int delay = v->integer[VR_delay_samples];
    double lag = v->real[VR_torque_time_constant];
    (void)time;
    (void)error; /* nothing fails: delay_samples <= DELAY_SLOTS is a parameter rule */
    if (delay != 0) { /* sensor_model.DelayLine.push */
        s->ring[s->next] = sample(v, s);
        s->next = (s->next + 1) % delay;
        s->filled = s->filled + 1 < delay ? s->filled + 1 : delay;
    }
    normal_draw(&s->generator);
    if (lag != 0.0) /* sensor_model.lagged_torque */
        s->tau_out = v->real[VR_u] + (s->tau_out - v->real[VR_u]) * exp(-step / lag);
    return 0;
}

void model_state_restored(void *state) { (void)state; }
