/* FlexibleLinkPlant: the flexible-link manipulator, the operations of
   fmus/plant/flexlink_dynamics.py and of the adapter flexlink_plant_fmu.py in the same order,
   so that results are bit-identical (docs/model.md). Sums run left to right from 0.0, as
   the Python module's explicit loops do (its dot(); not sum(), compensated from Python 3.12);
   x ** y is pow(). */
#include <math.h>
#include <string.h>

#include "model.h"

#define MAX_MODES 3
#define MAX_DIM (2 + 2 * MAX_MODES)

static const double MODE_ROOTS[MAX_MODES] = {PLANT_MODE_ROOTS};

typedef struct {
    /* the model for one parameter set (FlexibleLinkModel) */
    int n;
    double length, tau_min, tau_max, d_cos, d_sin, d_omega, b_hub, theta0, dtheta0;
    double J_t, a, m_tip, sm_den, hMh, mr0, g0;
    double u[MAX_MODES], omega_clamped[MAX_MODES], h[MAX_MODES], k[MAX_MODES], dmp[MAX_MODES];
    double c[MAX_MODES], ck[MAX_MODES], cd[MAX_MODES];
    /* the adapter's state */
    int integrator;
    double max_internal_step, rtol, atol, h_adaptive;
    double x[MAX_DIM];
    /* RK4's first stage of the last outputs, reusable if the step starts there */
    int stage_valid;
    double stage_time, stage_tau, stage_tau_ext, stage_derivative[MAX_DIM];
} Plant;

const size_t MODEL_STATE_SIZE = sizeof(Plant);

/* ---- parameters ---- */

static double py_max(double a, double b) { return b > a ? b : a; }

/* The cross rules, translated from their Python expressions (flexlink_dynamics.RULES). */
int model_cross_rule_holds(int first_vr, const double *numbers) {
    return generated_cross_rule_holds(first_vr, numbers);
}

/* M^-1 v for M = a I + m_tip u u' (Sherman-Morrison). */
static void solve_mass(const Plant *m, const double *v, double *out) {
    double inv_a;
    if (m->m_tip == 0.0) {
        inv_a = 1.0 / m->a;
        for (int i = 0; i < m->n; i++)
            out[i] = v[i] * inv_a;
        return;
    }
    double uv = 0.0;
    for (int i = 0; i < m->n; i++)
        uv += m->u[i] * v[i];
    double corr = m->m_tip * uv / m->sm_den;
    inv_a = 1.0 / m->a;
    for (int i = 0; i < m->n; i++)
        out[i] = (v[i] - corr * m->u[i]) * inv_a;
}

static void build_model(Plant *m, const Values *v) {
    const double *p = v->real;
    int n = v->integer[VR_n_modes];
    double length = p[VR_L], rho = p[VR_rho], ei = p[VR_EI], m_tip = p[VR_m_tip];
    double zeta = p[VR_zeta];
    m->n = n;
    m->length = length;
    m->tau_min = p[VR_tau_min];
    m->tau_max = p[VR_tau_max];
    m->d_cos = p[VR_d_cos];
    m->d_sin = p[VR_d_sin];
    m->d_omega = p[VR_d_omega];
    m->b_hub = p[VR_b_hub];
    m->theta0 = p[VR_theta0];
    m->dtheta0 = p[VR_dtheta0];
    m->J_t = p[VR_J_hub] + rho * pow(length, 3.0) / 3.0 + m_tip * pow(length, 2.0);
    m->a = rho * length;
    m->m_tip = m_tip;
    double sum_uu = 0.0;
    for (int i = 0; i < n; i++) {
        m->u[i] = i % 2 == 0 ? 2.0 : -2.0;
        m->omega_clamped[i] = pow(MODE_ROOTS[i] / length, 2.0) * sqrt(ei / rho);
        m->h[i] = rho * 2.0 * pow(length, 2.0) / pow(MODE_ROOTS[i], 2.0) + m_tip * length * m->u[i];
        double w = m->omega_clamped[i];
        m->k[i] = w * w * m->a;
        m->dmp[i] = 2.0 * zeta * w * m->a;
        sum_uu += m->u[i] * m->u[i];
    }
    m->sm_den = m->a + m_tip * sum_uu;
    solve_mass(m, m->h, m->c);
    m->hMh = 0.0;
    for (int i = 0; i < n; i++)
        m->hMh += m->h[i] * m->c[i];
    m->mr0 = m->J_t - m->hMh;
    m->g0 = 1.0 / m->mr0;
    for (int i = 0; i < n; i++) {
        m->ck[i] = m->c[i] * m->k[i];
        m->cd[i] = m->c[i] * m->dmp[i];
    }
}

void model_start(const Values *v, void *state) {
    Plant *m = state;
    memset(m, 0, sizeof *m);
    build_model(m, v);
    m->x[0] = m->theta0;
    m->x[1] = m->dtheta0;
    m->integrator = v->integer[VR_integrator];
    m->max_internal_step = v->real[VR_max_internal_step];
    m->rtol = v->real[VR_rtol];
    m->atol = v->real[VR_atol];
    m->h_adaptive = 0.0;
    m->stage_valid = 0;
}

/* ---- the model ---- */

static double saturate(const Plant *m, double tau) {
    if (tau > m->tau_max)
        return m->tau_max;
    if (tau < m->tau_min)
        return m->tau_min;
    return tau;
}

/* dx/dt for an already saturated torque (derivatives_applied). */
static void derivatives(const Plant *m, double t, const double *x, double tau_applied,
                        double tau_ext, double *out) {
    int n = m->n;
    double w = x[1];
    const double *delta = x + 2, *ddelta = x + 2 + n;
    double a = m->a, mt = m->m_tip;
    double d_dot_d = 0.0, dd_dot_d = 0.0, hd = 0.0, elastic = 0.0, dmd, vmd;
    for (int i = 0; i < n; i++) {
        d_dot_d += delta[i] * delta[i];
        dd_dot_d += ddelta[i] * delta[i];
        hd += m->h[i] * delta[i];
        elastic += m->ck[i] * delta[i] + m->cd[i] * ddelta[i];
    }
    if (mt != 0.0) {
        double ud = 0.0, uv = 0.0;
        for (int i = 0; i < n; i++)
            ud += m->u[i] * delta[i];
        for (int i = 0; i < n; i++)
            uv += m->u[i] * ddelta[i];
        dmd = a * d_dot_d + mt * ud * ud;
        vmd = a * dd_dot_d + mt * uv * ud;
    } else {
        dmd = a * d_dot_d;
        vmd = a * dd_dot_d;
    }
    double mr = m->mr0 + dmd;
    double tau_total = tau_applied + tau_ext
                       + mr * (m->d_cos * cos(m->d_omega * t) + m->d_sin * sin(x[0]));
    double ddtheta = (tau_total - (2.0 * vmd + m->b_hub + w * hd) * w + elastic) / mr;
    double rhs[MAX_MODES];
    for (int i = 0; i < n; i++)
        rhs[i] = m->dmp[i] * ddelta[i] + m->k[i] * delta[i];
    double w2 = w * w;
    double inv_a = 1.0 / a;
    if (mt != 0.0) {
        double ur = 0.0;
        for (int i = 0; i < n; i++)
            ur += m->u[i] * rhs[i];
        double corr = mt * ur / m->sm_den;
        for (int i = 0; i < n; i++)
            rhs[i] = rhs[i] - corr * m->u[i];
    }
    out[0] = w;
    out[1] = ddtheta;
    for (int i = 0; i < n; i++)
        out[2 + i] = ddelta[i];
    for (int i = 0; i < n; i++)
        out[2 + n + i] = w2 * delta[i] - m->c[i] * ddtheta - rhs[i] * inv_a;
}

void model_compute_outputs(Values *v, void *state) {
    Plant *m = state;
    const double *x = m->x;
    double tau = v->real[VR_tau], tau_ext = v->real[VR_tau_ext];
    double tau_applied = saturate(m, tau);
    derivatives(m, v->time, x, tau_applied, tau_ext, m->stage_derivative);
    double ddtheta = m->stage_derivative[1];
    int n = m->n;
    double w = x[1], a = m->a;
    double d_dot_d = 0.0, v_dot_v = 0.0, hv = 0.0, elastic = 0.0, dissipated = 0.0, tip = 0.0;
    double ud = 0.0, uv = 0.0;
    for (int i = 0; i < n; i++) {
        double di = x[2 + i], vi = x[2 + n + i], ui = m->u[i];
        d_dot_d += di * di;
        v_dot_v += vi * vi;
        hv += m->h[i] * vi;
        elastic += m->k[i] * di * di;
        dissipated += m->dmp[i] * vi * vi;
        tip += ui * di;
        ud += ui * di;
        uv += ui * vi;
    }
    double mt = m->m_tip;
    double dmd = a * d_dot_d + mt * ud * ud;
    double vmv = a * v_dot_v + mt * uv * uv;
    double disturbance = m->d_cos * cos(m->d_omega * v->time) + m->d_sin * sin(x[0]);
    double *out = v->real;
    out[VR_theta] = x[0];
    out[VR_dtheta] = w;
    out[VR_ddtheta] = ddtheta;
    out[VR_tip_deflection] = tip;
    out[VR_tip_angle] = x[0] + tip / m->length;
    out[VR_tau_applied] = tau_applied;
    out[VR_tau_total] = tau_applied + tau_ext + (m->mr0 + dmd) * disturbance;
    out[VR_Omega] = ddtheta - m->g0 * tau_applied;
    out[VR_energy] = 0.5 * (m->J_t + dmd) * w * w + w * hv + 0.5 * vmv + 0.5 * elastic;
    out[VR_power_dissipated] = m->b_hub * w * w + dissipated;
    out[VR_g0] = m->g0;
#ifdef MODEL_EXCHANGE
    for (int i = 0; i < MAX_MODES; i++) { /* the ME state vector's locals, 0 beyond n_modes */
        out[VR_delta_1 + i] = i < n ? x[2 + i] : 0.0;
        out[VR_delta_dot_1 + i] = i < n ? x[2 + n + i] : 0.0;
        out[VR_delta_ddot_1 + i] = i < n ? m->stage_derivative[2 + n + i] : 0.0;
    }
#endif
    m->stage_valid = 1;
    m->stage_time = v->time;
    m->stage_tau = tau;
    m->stage_tau_ext = tau_ext;
}

/* ---- integration across one communication step ---- */

static void rk4_advance(const Plant *m, double t, double *x, double step, double tau,
                        double tau_ext, double max_internal_step, const double *first_stage) {
    int dim = 2 + 2 * m->n;
    double tau_applied = saturate(m, tau);
    double quotient = ceil(step / max_internal_step - 1e-12);
    long n_sub = quotient < 1.0 ? 1 : (long)quotient;
    double hs = step / (double)n_sub, half = 0.5 * hs, h6 = hs / 6.0;
    double k1[MAX_DIM], k2[MAX_DIM], k3[MAX_DIM], k4[MAX_DIM], y[MAX_DIM];
    for (long k = 0; k < n_sub; k++) {
        double tk = t + (double)k * hs;
        if (first_stage && k == 0)
            memcpy(k1, first_stage, sizeof k1);
        else
            derivatives(m, tk, x, tau_applied, tau_ext, k1);
        for (int i = 0; i < dim; i++)
            y[i] = x[i] + half * k1[i];
        derivatives(m, tk + half, y, tau_applied, tau_ext, k2);
        for (int i = 0; i < dim; i++)
            y[i] = x[i] + half * k2[i];
        derivatives(m, tk + half, y, tau_applied, tau_ext, k3);
        for (int i = 0; i < dim; i++)
            y[i] = x[i] + hs * k3[i];
        derivatives(m, tk + hs, y, tau_applied, tau_ext, k4);
        for (int i = 0; i < dim; i++)
            x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
}

/* Dormand-Prince 5(4) tableau (Hairer, Norsett & Wanner, Solving ODEs I, table 5.2). */
#define A21 (1.0 / 5.0)
#define A31 (3.0 / 40.0)
#define A32 (9.0 / 40.0)
#define A41 (44.0 / 45.0)
#define A42 (-56.0 / 15.0)
#define A43 (32.0 / 9.0)
#define A51 (19372.0 / 6561.0)
#define A52 (-25360.0 / 2187.0)
#define A53 (64448.0 / 6561.0)
#define A54 (-212.0 / 729.0)
#define A61 (9017.0 / 3168.0)
#define A62 (-355.0 / 33.0)
#define A63 (46732.0 / 5247.0)
#define A64 (49.0 / 176.0)
#define A65 (-5103.0 / 18656.0)
#define B1 (35.0 / 384.0)
#define B3 (500.0 / 1113.0)
#define B4 (125.0 / 192.0)
#define B5 (-2187.0 / 6784.0)
#define B6 (11.0 / 84.0)
#define E1 (71.0 / 57600.0)
#define E3 (-71.0 / 16695.0)
#define E4 (71.0 / 1920.0)
#define E5 (-17253.0 / 339200.0)
#define E6 (22.0 / 525.0)
#define E7 (-1.0 / 40.0)

static double py_min(double a, double b) { return b < a ? b : a; }

/* One Dormand-Prince trial step of length hh from (tc, x): xn and the error ratio. */
static double dopri5_trial(const Plant *m, double tc, const double *x, double hh, double tau_applied,
                           double tau_ext, double rtol, double atol, double k[7][MAX_DIM],
                           double *xn) {
    int dim = 2 + 2 * m->n;
    double y[MAX_DIM];
    for (int i = 0; i < dim; i++)
        y[i] = x[i] + hh * A21 * k[0][i];
    derivatives(m, tc + hh / 5.0, y, tau_applied, tau_ext, k[1]);
    for (int i = 0; i < dim; i++)
        y[i] = x[i] + hh * (A31 * k[0][i] + A32 * k[1][i]);
    derivatives(m, tc + 3.0 * hh / 10.0, y, tau_applied, tau_ext, k[2]);
    for (int i = 0; i < dim; i++)
        y[i] = x[i] + hh * (A41 * k[0][i] + A42 * k[1][i] + A43 * k[2][i]);
    derivatives(m, tc + 4.0 * hh / 5.0, y, tau_applied, tau_ext, k[3]);
    for (int i = 0; i < dim; i++)
        y[i] = x[i] + hh * (A51 * k[0][i] + A52 * k[1][i] + A53 * k[2][i] + A54 * k[3][i]);
    derivatives(m, tc + 8.0 * hh / 9.0, y, tau_applied, tau_ext, k[4]);
    for (int i = 0; i < dim; i++)
        y[i] = x[i] + hh * (A61 * k[0][i] + A62 * k[1][i] + A63 * k[2][i] + A64 * k[3][i]
                            + A65 * k[4][i]);
    derivatives(m, tc + hh, y, tau_applied, tau_ext, k[5]);
    for (int i = 0; i < dim; i++)
        xn[i] = x[i] + hh * (B1 * k[0][i] + B3 * k[2][i] + B4 * k[3][i] + B5 * k[4][i]
                             + B6 * k[5][i]);
    derivatives(m, tc + hh, xn, tau_applied, tau_ext, k[6]);
    double err = 0.0;
    for (int i = 0; i < dim; i++) {
        double ei = hh * (E1 * k[0][i] + E3 * k[2][i] + E4 * k[3][i] + E5 * k[4][i]
                          + E6 * k[5][i] + E7 * k[6][i]);
        double sc = atol + rtol * py_max(fabs(x[i]), fabs(xn[i]));
        double r = fabs(ei) / sc;
        if (r > err)
            err = r;
    }
    return err;
}

/* Adaptive Dormand-Prince 5(4) from t to t + step (dopri5_advance); 0 or -1 with *error. */
static int dopri5_advance(const Plant *m, double t, double *x, double step, double tau,
                          double tau_ext, double rtol, double atol, double h_try,
                          double max_internal_step, double *h_next_out, Message *error) {
    int dim = 2 + 2 * m->n;
    char text[32];
    double tau_applied = saturate(m, tau);
    double t_end = t + step;
    double h = py_min(py_min(h_try > 0.0 ? h_try : step, max_internal_step), step);
    double tc = t, k[7][MAX_DIM], xn[MAX_DIM];
    derivatives(m, tc, x, tau_applied, tau_ext, k[0]);
    double h_next = h;
    for (long iteration = 0; iteration < 1000000; iteration++) {
        double remaining = t_end - tc;
        if (remaining <= 1e-15 * py_max(1.0, fabs(t_end)))
            break;
        int last = h >= remaining;
        double hh = last ? remaining : h;
        double err = dopri5_trial(m, tc, x, hh, tau_applied, tau_ext, rtol, atol, k, xn);
        if (err != err) {
            message_append(error, "non-finite state in the adaptive integrator at t = %s",
                           python_repr(tc, text));
            return -1;
        }
        double factor = err == 0.0 ? 5.0 : py_min(5.0, py_max(0.2, 0.9 * pow(err, -0.2)));
        if (err <= 1.0) {
            tc = last ? t_end : tc + hh;
            memcpy(x, xn, sizeof(double) * (size_t)dim);
            memcpy(k[0], k[6], sizeof k[0]); /* first-same-as-last */
            if (!last) {
                h = py_min(hh * factor, max_internal_step);
                h_next = h;
            } else {
                h_next = py_min(py_max(h, hh) * (hh >= h ? factor : 1.0), max_internal_step);
            }
        } else {
            h = hh * py_max(0.2, factor);
            if (h < 1e-14 * py_max(1.0, fabs(tc))) {
                message_append(error, "step size underflow in the adaptive integrator at t = %s",
                               python_repr(tc, text));
                return -1;
            }
        }
    }
    *h_next_out = h_next;
    return 0;
}

static int state_is_finite(const Plant *m, Message *error) {
    char text[32];
    int dim = 2 + 2 * m->n, finite = 1;
    for (int i = 0; i < dim; i++)
        if (m->x[i] - m->x[i] != 0.0)
            finite = 0;
    if (finite)
        return 1;
    message_append(error, "the plant state is not finite: [");
    for (int i = 0; i < dim; i++)
        message_append(error, i ? ", %s" : "%s", python_repr(m->x[i], text));
    message_append(error, "]");
    return 0;
}

int model_advance(const Values *v, void *state, double time, double step, Message *error) {
    Plant *m = state;
    double tau = v->real[VR_tau], tau_ext = v->real[VR_tau_ext];
    if (fabs(time - v->time) <= 1e-9 * step)
        time = v->time; /* the same communication point, up to the host's rounding */
    if (m->integrator == 1) {
        int reuse = m->stage_valid && m->stage_time == time && m->stage_tau == tau
                    && m->stage_tau_ext == tau_ext;
        double first_stage[MAX_DIM];
        if (reuse)
            memcpy(first_stage, m->stage_derivative, sizeof first_stage);
        m->stage_valid = 0;
        rk4_advance(m, time, m->x, step, tau, tau_ext, m->max_internal_step,
                    reuse ? first_stage : NULL);
    } else {
        double x[MAX_DIM]; /* the state changes only if the whole step succeeds */
        memcpy(x, m->x, sizeof x);
        m->stage_valid = 0;
        if (dopri5_advance(m, time, x, step, tau, tau_ext, m->rtol, m->atol, m->h_adaptive,
                           m->max_internal_step, &m->h_adaptive, error) != 0)
            return -1;
        memcpy(m->x, x, sizeof x);
    }
    return state_is_finite(m, error) ? 0 : -1;
}

void model_state_restored(void *state) { ((Plant *)state)->stage_valid = 0; }

#ifdef MODEL_EXCHANGE
#if N_CONTINUOUS_STATES != MAX_DIM
#error "the ME state vector (native_me.py) and plant.c's MAX_MODES disagree"
#endif

/* The ME state vector (theta, dtheta, delta_1..MAX_MODES, delta_dot_1..MAX_MODES) into the
   plant's packed state; the modes beyond n_modes are not part of the model and stay 0. */
void model_set_continuous_states(void *state, const double *x) {
    Plant *m = state;
    int n = m->n;
    m->x[0] = x[0];
    m->x[1] = x[1];
    for (int i = 0; i < n; i++) {
        m->x[2 + i] = x[2 + i];
        m->x[2 + n + i] = x[2 + MAX_MODES + i];
    }
    m->stage_valid = 0;
}
#endif
