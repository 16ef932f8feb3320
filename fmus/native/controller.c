/* NesoAtsmcController: the NESO observer and the five laws, the operations of
   fmus/controller/neso_observer.py and neso_atsmc_laws.py in the same order, so that results
   are bit-identical (docs/controller.md). One function pair per law: law_N computes the
   output terms at a communication point, advance_law_N integrates its states across a step.
   The parameter rules (ranges, integer and odd flags, the sentences of the error messages)
   are generated into model_config.h from the Python model's declarations; the predicates of
   the cross-parameter rules are here. Start rule, as the Python controller's: the observer and
   the law start from the inputs of the first doStep, and outputs read before it follow the
   current inputs (docs/hosting.md). */
#include <math.h>
#include <string.h>

#include "model.h"

#define PI 3.141592653589793
#define HALF_PI (0.5 * PI)

enum { LINEAR = 1, FAL = 2, GUO_ZHAO = 3 };
enum { SAMPLED = 1, HOLD = 2 };
enum { SAMPLED_READING = 1, CONTINUOUS_READING = 2 }; /* the parameter reading */

typedef struct {
    double g0, delta, a1, a2, a3, eps, gz_amplitude;
    int kind, discretization, exact;
    double x1, x2, x3, h_last, max_substep, d2, inv_d, inv_d2;
    double phi_h, phi[9], gain_h, gains[3];
} Observer;

/* (u, s, adaptive gain, then what the law's advance needs) */
typedef struct {
    double u, s, gain, term1, term2;
} Terms;

typedef struct {
    int law, use_measured_torque, continuous;
    double g0, qp, lam, inv_lam_g0, beta1, beta2, K, z, eta, zeta;
    double kp, ki, kd, kd_g0, m1, m2, alpha, inv_ell, b, cf_eps, cf_u0;
    double st_c, st_gamma, st_a_min, st_omega, st_mu, st_eps, st_a0;
    double wc, pid_kp, pid_ki, pid_kd, pid_u_limit, x2_hat0, Omega_hat0, theta_hat0;
    int anti_windup; /* safeguards of laws 1 and 2 (docs/robustness.md#safeguards) */
    double theta_hat_max, sigma, relay_eps, sign_layer, shortfall;
    int predict_held, pairing_on; /* the measured-torque safeguards: torque_pairing.py */
    double restart_innovation, x1_hat0_error;
    double pair_delay, pair_slot, pair_has_prev, pair_prev_command, pair_prev_stale;
    double pair_prev_y, pair_prev_r, pair_prev_dr, pair_prev_ddr, pair_prev_gap;
    double back_valid, back_x1, back_x2, back_x3, back_h_last, back_y, back_h;
    double transient_time; /* the prescribed transient: transient_profile.py */
    double prof_started, prof_t0, prof_e0, prof_de0;
    Observer observer;
    double theta_hat, int_s, int_sgn_s, int_F_e1, u_s, u_s_started, st_w, st_a, pid_int;
    int awaiting_first_step; /* start from the inputs of the first doStep */
    int last_valid;
    double last_y, last_r, last_dr, last_ddr;
    Terms last_terms;
} Controller;

const size_t MODEL_STATE_SIZE = sizeof(Controller);

static double py_max(double a, double b) { return b > a ? b : a; }

static double sgn(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 0.0; }

/* |x|^a sgn x */
static double spow(double x, double a) {
    if (x > 0.0)
        return pow(x, a);
    if (x < 0.0)
        return -pow(-x, a);
    return 0.0;
}

/* ---- parameters: the cross rules, translated from their Python expressions ---- */

int model_cross_rule_holds(int first_vr, const double *numbers) {
    return generated_cross_rule_holds(first_vr, numbers);
}

/* ---- the observer (neso_observer.NesoObserver) ---- */

static double fal(double r, double a, double eps) {
    if (r > eps)
        return pow(r, a);
    if (r < -eps)
        return -pow(-r, a);
    return r * pow(eps, a - 1.0);
}

static double guo_zhao_phi(double r, double amplitude) {
    if (r > HALF_PI)
        return amplitude;
    if (r < -HALF_PI)
        return -amplitude;
    return amplitude * sin(r);
}

static void observer_init(Observer *o, const Values *v) {
    const double *p = v->real;
    memset(o, 0, sizeof *o);
    o->g0 = p[VR_g0];
    o->delta = p[VR_delta];
    o->kind = v->integer[VR_observer];
    o->discretization = v->integer[VR_obs_discretization];
    o->a1 = p[VR_fal_a1];
    o->a2 = p[VR_fal_a2];
    o->a3 = p[VR_fal_a3];
    o->eps = p[VR_fal_eps];
    o->gz_amplitude = p[VR_gz_amplitude];
    o->d2 = o->delta * o->delta;
    o->inv_d = 1.0 / o->delta;
    o->inv_d2 = o->inv_d * o->inv_d;
    o->exact = o->kind == LINEAR;
    double c1 = 3.0, c2 = 3.0, c3 = 1.0;
    if (o->kind == FAL) {
        c1 = 3.0 * py_max(1.0, pow(o->eps, o->a1 - 1.0));
        c2 = 3.0 * py_max(1.0, pow(o->eps, o->a2 - 1.0));
        c3 = 1.0 * py_max(1.0, pow(o->eps, o->a3 - 1.0));
    } else if (o->kind == GUO_ZHAO) {
        c2 = 3.0 + o->gz_amplitude;
    }
    double rho = 2.0 * py_max(py_max(c1, sqrt(c2)), pow(0.5 * c3, 1.0 / 3.0));
    o->max_substep = 2.0 * o->delta / rho;
    o->phi_h = -1.0;
    o->phi[0] = o->phi[4] = o->phi[8] = 1.0;
}

static void sampled_gains(double delta, double h, double gains[3]) {
    if (h <= 0.0) {
        gains[0] = gains[1] = gains[2] = 0.0;
        return;
    }
    double beta = exp(-h / delta);
    double one = 1.0 - beta;
    if (one == 0.0) { /* h so small that beta rounds to 1: the gains' limit ~ 0 (the twin's) */
        gains[0] = gains[1] = gains[2] = 0.0;
        return;
    }
    gains[0] = 1.0 - pow(beta, 3.0);
    gains[1] = 1.5 * one * one * (1.0 + beta) / h;
    gains[2] = pow(one, 3.0) / (h * h);
}

/* Sampled observer: psi_i(e) = delta^2 g_i(e / delta^2) / k_i (= e when linear). */
static void shaped_innovation(const Observer *o, double e, double psi[3]) {
    psi[0] = psi[1] = psi[2] = e;
    if (o->kind == LINEAR)
        return;
    double r = e * o->inv_d2, d2 = o->d2;
    if (o->kind == FAL) {
        psi[0] = d2 * fal(r, o->a1, o->eps);
        psi[1] = d2 * fal(r, o->a2, o->eps);
        psi[2] = d2 * fal(r, o->a3, o->eps);
    } else {
        psi[1] = e + d2 * guo_zhao_phi(r, o->gz_amplitude) / 3.0;
    }
}

/* Continuous observer: (delta g1, g2, g3 / delta) at the error e = y - x1_hat. */
static void corrections(const Observer *o, double e, double c[3]) {
    double r = e * o->inv_d2;
    if (o->kind == LINEAR) {
        c[0] = 3.0 * o->delta * r;
        c[1] = 3.0 * r;
        c[2] = r * o->inv_d;
    } else if (o->kind == FAL) {
        c[0] = 3.0 * o->delta * fal(r, o->a1, o->eps);
        c[1] = 3.0 * fal(r, o->a2, o->eps);
        c[2] = fal(r, o->a3, o->eps) * o->inv_d;
    } else {
        c[0] = 3.0 * o->delta * r;
        c[1] = 3.0 * r + guo_zhao_phi(r, o->gz_amplitude);
        c[2] = r * o->inv_d;
    }
}

/* (x1_hat, x2_hat, Omega_hat) at the current communication point, y measured there. */
static void estimates(Observer *o, double y, double x[3]) {
    if (o->discretization == HOLD) {
        x[0] = o->x1;
        x[1] = o->x2;
        x[2] = o->x3;
        return;
    }
    double h = o->h_last, psi[3];
    if (h != o->gain_h) {
        sampled_gains(o->delta, h, o->gains);
        o->gain_h = h;
    }
    shaped_innovation(o, y - o->x1, psi);
    x[0] = o->x1 + o->gains[0] * psi[0];
    x[1] = o->x2 + o->gains[1] * psi[1];
    x[2] = o->x3 + o->gains[2] * psi[2];
}

static void zoh_transition(double omega, double h, double phi[9]) {
    double a = omega * h, ex = exp(-a), a2 = a * a;
    phi[0] = ex * (1.0 - 2.0 * a + 0.5 * a2);
    phi[1] = ex * h * (1.0 - 0.5 * a);
    phi[2] = ex * 0.5 * h * h;
    phi[3] = ex * omega * (a2 - 3.0 * a);
    phi[4] = ex * (1.0 + a - a2);
    phi[5] = ex * h * (1.0 + a);
    phi[6] = ex * omega * omega * (0.5 * a2 - a);
    phi[7] = -ex * omega * 0.5 * a2;
    phi[8] = ex * (1.0 + a + 0.5 * a2);
}

static void advance_exact(Observer *o, double h, double y, double u_obs) {
    if (h != o->phi_h) {
        zoh_transition(o->inv_d, h, o->phi);
        o->phi_h = h;
    }
    const double *p = o->phi;
    double z1 = o->x1 - y, z2 = o->x2, z3 = o->x3 + o->g0 * u_obs;
    o->x1 = y + p[0] * z1 + p[1] * z2 + p[2] * z3;
    o->x2 = p[3] * z1 + p[4] * z2 + p[5] * z3;
    o->x3 = -o->g0 * u_obs + p[6] * z1 + p[7] * z2 + p[8] * z3;
}

static void observer_derivatives(const Observer *o, double x1, double x2, double x3, double y,
                                 double u_obs, double d[3]) {
    double c[3];
    corrections(o, y - x1, c);
    d[0] = x2 + c[0];
    d[1] = x3 + c[1] + o->g0 * u_obs;
    d[2] = c[2];
}

static void advance_rk4(Observer *o, double h, double y, double u_obs, double max_substep) {
    double quotient = ceil(h / max_substep - 1e-9);
    long n_sub = quotient < 1.0 ? 1 : (long)quotient;
    double hs = h / (double)n_sub, half = 0.5 * hs, sixth = hs / 6.0;
    double x1 = o->x1, x2 = o->x2, x3 = o->x3, a[3], b[3], c[3], d[3];
    for (long k = 0; k < n_sub; k++) {
        observer_derivatives(o, x1, x2, x3, y, u_obs, a);
        observer_derivatives(o, x1 + half * a[0], x2 + half * a[1], x3 + half * a[2], y, u_obs, b);
        observer_derivatives(o, x1 + half * b[0], x2 + half * b[1], x3 + half * b[2], y, u_obs, c);
        observer_derivatives(o, x1 + hs * c[0], x2 + hs * c[1], x3 + hs * c[2], y, u_obs, d);
        x1 += sixth * (a[0] + 2.0 * (b[0] + c[0]) + d[0]);
        x2 += sixth * (a[1] + 2.0 * (b[1] + c[1]) + d[1]);
        x3 += sixth * (a[2] + 2.0 * (b[2] + c[2]) + d[2]);
    }
    o->x1 = x1;
    o->x2 = x2;
    o->x3 = x3;
}

/* Across a communication step of length h > 0; y (at its start) and u_obs held. */
static void observer_advance(Observer *o, double h, double y, double u_obs) {
    if (o->discretization == HOLD) {
        if (o->exact)
            advance_exact(o, h, y, u_obs);
        else
            advance_rk4(o, h, y, u_obs, o->max_substep);
    } else {
        double x[3];
        estimates(o, y, x);
        double acc = x[2] + o->g0 * u_obs;
        o->x1 = x[0] + h * (x[1] + 0.5 * h * acc);
        o->x2 = x[1] + h * acc;
        o->x3 = x[2];
    }
    o->h_last = h;
}

/* ---- safeguards of laws 1 and 2, each off by default: Safeguards of neso_control_laws.py ---- */

static int guard_allows(const Controller *m, double effect_on_u) {
    return !(m->shortfall * effect_on_u > 0.0);
}

static double guard_adapt(const Controller *m, double theta_hat, double increment, double h) {
    if (m->shortfall != 0.0) increment = 0.0;
    if (m->sigma > 0.0) theta_hat -= h * m->sigma * (theta_hat - m->theta_hat0);
    theta_hat += increment;
    if (m->theta_hat_max > 0.0 && theta_hat > m->theta_hat_max) theta_hat = m->theta_hat_max;
    return theta_hat;
}

static double sat1(double x) { return x < -1.0 ? -1.0 : x > 1.0 ? 1.0 : x; }

/* ---- law 1: ATSMC (eq. 17) ---- */

static Terms law1(const Controller *m, double y, double r, double dr, double ddr, const double *x) {
    double e1 = y - r, e2 = x[1] - dr;
    double integrand = m->relay_eps > 0.0
        ? m->beta2 * fal(e2, m->qp, m->relay_eps) + m->beta1 * fal(e1, m->qp, m->relay_eps)
        : m->beta2 * spow(e2, m->qp) + m->beta1 * spow(e1, m->qp);
    double s = m->lam * e2 + m->int_s;
    double sg = m->sign_layer > 0.0 ? sat1(s / m->sign_layer) : sgn(s);
    double u = -m->inv_lam_g0 * (m->lam * (x[2] - ddr) + integrand + m->theta_hat * sg
                                 + m->K * pow(fabs(s), m->z) * sg + m->eta * m->int_sgn_s);
    return (Terms){u, s, m->theta_hat, integrand, sg};
}

static void advance_law1(Controller *m, double h, const Terms *t) {
    if (guard_allows(m, -t->term1)) m->int_s += h * t->term1;
    if (guard_allows(m, -t->term2)) m->int_sgn_s += h * t->term2;
    m->theta_hat = guard_adapt(m, m->theta_hat, h * m->zeta * fabs(t->s), h);
}

/* ---- law 2: chattering-free integral ATSMC (eqs. 27-33) ---- */

static Terms law2(const Controller *m, double y, double r, double dr, double ddr, const double *x) {
    double e1 = y - r, e2 = x[1] - dr;
    double f1 = fal(e1, m->qp, m->cf_eps);
    double s = m->kp * e1 + m->ki * m->int_F_e1 + m->kd * e2;
    double u_eq = -(m->kp * e2 + m->ki * f1 + m->kd * (x[2] - ddr)) / m->kd_g0;
    double u_s = m->u_s_started != 0.0 ? m->u_s : m->cf_u0 - u_eq;
    return (Terms){u_eq + u_s, s, m->theta_hat, f1, u_s};
}

static void advance_law2(Controller *m, double h, const Terms *t) {
    double u_s = t->term2;
    double sdot = m->kd_g0 * u_s;
    m->int_F_e1 += h * t->term1;
    if (u_s != 0.0) {
        double push = (m->theta_hat + m->m2 * pow(fabs(sdot), m->alpha)) / m->kd_g0;
        double next = (u_s - h * push * sgn(u_s)) / (1.0 + h * (m->b + m->m1));
        u_s = next * u_s <= 0.0 ? 0.0 : next;
    }
    m->theta_hat = guard_adapt(m, m->theta_hat, h * fabs(sdot) * m->inv_ell, h);
    m->u_s = u_s;
    m->u_s_started = 1.0;
}

/* ---- law 3: adaptive super-twisting NTSM (reconstructed) ---- */

static Terms law3(const Controller *m, double y, double r, double dr, double ddr, const double *x) {
    double e1 = y - r, e2 = x[1] - dr, gamma = m->st_gamma;
    double s = e1 + spow(e2, gamma) / m->st_c;
    double sg = sgn(s), a = m->st_a;
    double v = -a * sqrt(fabs(s)) * sg + m->st_w;
    double u = (ddr - (m->st_c / gamma) * spow(e2, 2.0 - gamma) + v) / m->g0;
    return (Terms){u, s, a, sg, 0.0};
}

static void advance_law3(Controller *m, double h, const Terms *t) {
    double a = t->gain, sg = t->term1;
    m->st_w -= h * m->st_eps * a * sg;
    a += h * m->st_omega * sgn(fabs(t->s) - m->st_mu);
    m->st_a = a > m->st_a_min ? a : m->st_a_min;
}

/* ---- law 4: linear ADRC ---- */

static Terms law4(const Controller *m, double y, double r, double dr, double ddr, const double *x) {
    (void)y;
    double wc = m->wc;
    double u = (wc * wc * (r - x[0]) + 2.0 * wc * (dr - x[1]) + ddr - x[2]) / m->g0;
    return (Terms){u, 0.0, 0.0, 0.0, 0.0};
}

static void advance_law4(Controller *m, double h, const Terms *t) {
    (void)m;
    (void)h;
    (void)t;
}

/* ---- law 5: PID ---- */

static Terms law5(const Controller *m, double y, double r, double dr, double ddr, const double *x) {
    (void)ddr;
    double e = y - r;
    double u = -(m->pid_kp * e + m->pid_ki * m->pid_int + m->pid_kd * (x[1] - dr));
    return (Terms){u, 0.0, 0.0, e, 0.0};
}

static void advance_law5(Controller *m, double h, const Terms *t) {
    double u = t->u, e = t->term1;
    if (fabs(u) >= m->pid_u_limit && e * u < 0.0)
        return; /* integrating would wind up further */
    m->pid_int += h * e;
}

typedef Terms (*LawTerms)(const Controller *, double, double, double, double, const double *);
typedef void (*LawAdvance)(Controller *, double, const Terms *);

/* generated from neso_control_laws.LAWS: law N is LAW_TERMS[N - 1] */
static const LawTerms LAW_TERMS[N_LAWS] = {LAW_TERMS_FUNCTIONS};
static const LawAdvance LAW_ADVANCE[N_LAWS] = {LAW_ADVANCE_FUNCTIONS};

/* ---- the continuous reading (NesoAtsmcModel.rates, advance_continuous) ---- */

/* n: 3 + the law's states (law 5: pid_int); d/dt of x = (x1, x2, x3, pid_int), inputs held */
static void continuous_rates(Controller *m, int n, const double *x, double y, double r, double dr,
                             double ddr, double tau_measured, double *d) {
    if (n > 3)
        m->pid_int = x[3];
    Terms t = LAW_TERMS[m->law - 1](m, y, r, dr, ddr, x);
    observer_derivatives(&m->observer, x[0], x[1], x[2], y,
                         m->use_measured_torque ? tau_measured : t.u, d);
    if (n > 3)
        d[3] = fabs(t.u) >= m->pid_u_limit && t.term1 * t.u < 0.0 ? 0.0 : t.term1;
}

/* The inputs y, r, dr, ddr, tau_applied at s seconds into the step: held, or their Taylor
   polynomials when the host set input derivatives (input_at). */
typedef struct {
    double y, r, dr, ddr, tau_measured;
} Inputs;

static Inputs inputs_at(const Values *v, double s) {
    Inputs in = {input_at(v, VR_y, s), input_at(v, VR_r, s), input_at(v, VR_dr, s),
                 input_at(v, VR_ddr, s), input_at(v, VR_tau_applied, s)};
    return in;
}

static void rates_at(Controller *m, int n, const double *x, const Values *v, double s, double *d) {
    Inputs in = inputs_at(v, s);
    continuous_rates(m, n, x, in.y, in.r, in.dr, in.ddr, in.tau_measured, d);
}

/* RK4 on observer and law together in ceil(h / max_substep) equal substeps, the inputs held
   (or, with input derivatives, their polynomials at each stage's time) */
static void advance_continuous(Controller *m, double h, const Values *v) {
    Observer *o = &m->observer;
    int n = m->law == 5 ? 4 : 3;
    double quotient = ceil(h / o->max_substep - 1e-9);
    long n_sub = quotient < 1.0 ? 1 : (long)quotient;
    double hs = h / (double)n_sub, half = 0.5 * hs, sixth = hs / 6.0;
    double x[4] = {o->x1, o->x2, o->x3, m->pid_int}, s[4], a[4], b[4], c[4], d[4];
    for (long k = 0; k < n_sub; k++) {
        double tk = (double)k * hs;
        rates_at(m, n, x, v, tk, a);
        for (int i = 0; i < n; i++) s[i] = x[i] + half * a[i];
        rates_at(m, n, s, v, tk + half, b);
        for (int i = 0; i < n; i++) s[i] = x[i] + half * b[i];
        rates_at(m, n, s, v, tk + half, c);
        for (int i = 0; i < n; i++) s[i] = x[i] + hs * c[i];
        rates_at(m, n, s, v, tk + hs, d);
        for (int i = 0; i < n; i++) x[i] = x[i] + sixth * (a[i] + 2.0 * (b[i] + c[i]) + d[i]);
    }
    o->x1 = x[0];
    o->x2 = x[1];
    o->x3 = x[2];
    o->h_last = h;
    if (n > 3)
        m->pid_int = x[3];
}

/* ---- the model (neso_atsmc_laws.NesoAtsmcModel) ---- */

static void initialize(Controller *m, double y0, int restart) {
    Observer *o = &m->observer;
    m->last_valid = 0;
    o->x1 = restart ? y0 : y0 - m->x1_hat0_error;
    o->x2 = m->x2_hat0;
    o->x3 = m->Omega_hat0;
    o->h_last = 0.0;
    m->theta_hat = m->theta_hat0;
    m->int_s = m->int_sgn_s = m->int_F_e1 = m->u_s = m->u_s_started = m->st_w = 0.0;
    m->st_a = m->st_a0;
    m->pid_int = 0.0;
    m->pair_delay = -1.0; /* torque_pairing.TorquePairing.reset */
    m->pair_slot = m->pair_has_prev = m->pair_prev_command = m->pair_prev_stale = 0.0;
    m->pair_prev_y = m->pair_prev_r = m->pair_prev_dr = m->pair_prev_ddr = 0.0;
    m->pair_prev_gap = 0.0;
    m->back_valid = m->back_x1 = m->back_x2 = m->back_x3 = m->back_h_last = 0.0;
    m->back_y = m->back_h = 0.0;
    m->prof_started = m->prof_t0 = m->prof_e0 = m->prof_de0 = 0.0;
}

void model_start(const Values *v, void *state) {
    Controller *m = state;
    const double *p = v->real;
    memset(m, 0, sizeof *m);
    m->law = v->integer[VR_law];
    m->use_measured_torque = v->integer[VR_use_measured_torque] == 1;
    m->anti_windup = v->integer[VR_anti_windup] == 1;
    m->theta_hat_max = p[VR_theta_hat_max];
    m->sigma = p[VR_sigma];
    m->relay_eps = p[VR_l1_relay_eps];
    m->sign_layer = p[VR_l1_sign_layer];
    m->predict_held = v->integer[VR_predict_held_inputs] == 1;
    m->pairing_on = m->use_measured_torque || m->anti_windup || m->predict_held;
    m->restart_innovation = p[VR_restart_innovation];
    m->x1_hat0_error = p[VR_x1_hat0_error];
    m->transient_time = p[VR_transient_time];
    m->g0 = p[VR_g0];
    observer_init(&m->observer, v);
    m->continuous = v->integer[VR_reading] == CONTINUOUS_READING;
    if (m->continuous)
        m->observer.discretization = HOLD;
    m->qp = (double)v->integer[VR_q] / (double)v->integer[VR_p];
    m->lam = p[VR_lambda];
    m->inv_lam_g0 = 1.0 / (p[VR_lambda] * p[VR_g0]);
    m->beta1 = p[VR_beta1];
    m->beta2 = p[VR_beta2];
    m->K = p[VR_K];
    m->z = p[VR_z];
    m->eta = p[VR_eta];
    m->zeta = p[VR_zeta];
    m->kp = p[VR_kp];
    m->ki = p[VR_ki];
    m->kd = p[VR_kd];
    m->kd_g0 = p[VR_kd] * p[VR_g0];
    m->m1 = p[VR_m1];
    m->m2 = p[VR_m2];
    m->alpha = p[VR_alpha];
    m->inv_ell = 1.0 / p[VR_ell];
    m->b = p[VR_b];
    m->cf_eps = p[VR_cf_eps];
    m->cf_u0 = p[VR_cf_u0];
    m->st_c = p[VR_st_c];
    m->st_gamma = (double)v->integer[VR_st_p] / (double)v->integer[VR_st_q];
    m->st_a_min = p[VR_st_a_min];
    m->st_omega = p[VR_st_omega];
    m->st_mu = p[VR_st_mu];
    m->st_eps = p[VR_st_eps];
    m->st_a0 = p[VR_st_a0];
    m->wc = p[VR_adrc_wc];
    m->pid_kp = p[VR_pid_kp];
    m->pid_ki = p[VR_pid_ki];
    m->pid_kd = p[VR_pid_kd];
    m->pid_u_limit = p[VR_pid_u_limit];
    m->x2_hat0 = p[VR_x2_hat0];
    m->Omega_hat0 = p[VR_Omega_hat0];
    m->theta_hat0 = p[VR_theta_hat0];
    initialize(m, v->real[VR_y], 0);
    m->awaiting_first_step = 1;
}

/* ---- the measured-torque safeguards (torque_pairing.py, NesoAtsmcModel) ---- */

static int restart_due(const Controller *m, double y) {
    return m->restart_innovation > 0.0 && fabs(y - m->observer.x1) > m->restart_innovation;
}

static int torque_matches(double tau, double u) {
    double scale = fabs(u) > 1.0 ? fabs(u) : 1.0;
    return fabs(u - tau) <= 1e-9 * scale;
}

static double pair_candidate(const Controller *m, double delay, double slot, double command,
                             double stale) {
    if (delay == 0.0)
        return slot == 0.0 ? command : stale;
    return slot == 0.0 ? m->pair_prev_command : m->pair_prev_stale;
}

/* Pair tau with a candidate, the current pairing first; the gap u - tau of the paired one. */
static double pair_observe(Controller *m, double tau, double command, double stale) {
    double order[5][2];
    int n = 0;
    if (m->pair_delay != -1.0) {
        order[n][0] = m->pair_delay;
        order[n++][1] = m->pair_slot;
    }
    order[n][0] = 0.0;
    order[n++][1] = 0.0;
    order[n][0] = 0.0;
    order[n++][1] = 1.0;
    if (m->pair_has_prev != 0.0) {
        order[n][0] = 1.0;
        order[n++][1] = 0.0;
        order[n][0] = 1.0;
        order[n++][1] = 1.0;
    }
    for (int i = 0; i < n; i++) {
        if (torque_matches(tau, pair_candidate(m, order[i][0], order[i][1], command, stale))) {
            m->pair_delay = order[i][0];
            m->pair_slot = order[i][1];
            break;
        }
    }
    if (m->pair_delay == -1.0)
        return 0.0;
    if (m->pair_delay == 1.0 && m->pair_has_prev == 0.0)
        return 0.0;
    double u = pair_candidate(m, m->pair_delay, m->pair_slot, command, stale);
    double gap = torque_matches(tau, u) ? 0.0 : u - tau;
    m->pair_prev_gap = gap;
    return gap;
}

static double pair_forward_guess(const Controller *m, double tau, double command, double stale) {
    double guess = m->pair_slot == 0.0 ? command : stale, gap = m->pair_prev_gap;
    if (gap != 0.0 && (guess - tau) * gap > 0.0)
        return tau;
    return guess;
}

/* ---- the prescribed transient (transient_profile.TransientProfile) ---- */

static void profile_start(Controller *m, double t, double e0, double de0) {
    if (m->transient_time > 0.0 && m->prof_started == 0.0) {
        m->prof_started = 1.0;
        m->prof_t0 = t;
        m->prof_e0 = e0;
        m->prof_de0 = de0;
    }
}

/* (r, r', r'') plus the profile at t, which starts from y - r and x2_hat - r' (_shaped) */
static void shaped(const Controller *m, double t, double y, double *r, double *dr, double *ddr) {
    double duration = m->transient_time;
    if (duration <= 0.0)
        return;
    double e0 = y - *r, de0 = m->observer.x2 - *dr, t0 = t;
    if (m->prof_started != 0.0) {
        t0 = m->prof_t0;
        e0 = m->prof_e0;
        de0 = m->prof_de0;
    }
    double s = (t - t0) / duration;
    if (s >= 1.0)
        return;
    if (s < 0.0)
        s = 0.0;
    double h0 = 1.0 + s * s * s * (-10.0 + s * (15.0 - 6.0 * s));
    double h0_d = s * s * (-30.0 + s * (60.0 - 30.0 * s));
    double h0_dd = s * (-60.0 + s * (180.0 - 120.0 * s));
    double h1 = s + s * s * s * (-6.0 + s * (8.0 - 3.0 * s));
    double h1_d = 1.0 + s * s * (-18.0 + s * (32.0 - 15.0 * s));
    double h1_dd = s * (-36.0 + s * (96.0 - 60.0 * s));
    double p = e0 * h0 + de0 * duration * h1;
    double dp = e0 * h0_d / duration + de0 * h1_d;
    double ddp = (e0 * h0_dd / duration + de0 * h1_dd) / duration;
    *r = *r + p;
    *dr = *dr + dp;
    *ddr = *ddr + ddp;
}

static Terms terms_at(Controller *m, double time, double y, double r, double dr, double ddr,
                      double x[3]) {
    estimates(&m->observer, y, x);
    shaped(m, time, y, &r, &dr, &ddr);
    return LAW_TERMS[m->law - 1](m, y, r, dr, ddr, x);
}

/* The outputs at the end of the last step, its inputs held (NesoAtsmcModel._predicted_output). */
static Terms predicted_terms(Controller *m, double time, double r, double dr, double ddr,
                             double x[3], double *r_new) {
    const Observer *o = &m->observer;
    double h = o->h_last;
    x[0] = o->x1;
    x[1] = o->x2;
    x[2] = o->x3;
    *r_new = r + h * (dr + 0.5 * h * ddr);
    double dr_new = dr + h * ddr, r_law = *r_new, ddr_law = ddr;
    shaped(m, time, x[0], &r_law, &dr_new, &ddr_law);
    return LAW_TERMS[m->law - 1](m, x[0], r_law, dr_new, ddr_law, x);
}

static int inputs_held(const Controller *m, double y, double r, double dr, double ddr) {
    return m->predict_held && m->pair_has_prev != 0.0 && m->pair_prev_y == y && m->pair_prev_r == r
           && m->pair_prev_dr == dr && m->pair_prev_ddr == ddr;
}

static void write_outputs(double *io, const Terms *t, double e, const double *x) {
    io[VR_u] = t->u;
    io[VR_e] = e;
    io[VR_s] = t->s;
    io[VR_x1_hat] = x[0];
    io[VR_x2_hat] = x[1];
    io[VR_Omega_hat] = x[2];
    io[VR_theta_hat] = t->gain;
}

void model_compute_outputs(Values *v, void *state) {
    Controller *m = state;
    double *io = v->real, x[3];
    double y = io[VR_y], r = io[VR_r], dr = io[VR_dr], ddr = io[VR_ddr];
    if (m->awaiting_first_step) /* the start the current inputs would give */
        initialize(m, y, 0);
    if (inputs_held(m, y, r, dr, ddr)) {
        double r_new;
        Terms t = predicted_terms(m, v->time, r, dr, ddr, x, &r_new);
        m->last_valid = 0;
        write_outputs(io, &t, x[0] - r_new, x);
        return;
    }
    if (restart_due(m, y)) { /* computed on a copy of the state */
        Controller saved = *m;
        initialize(m, y, 1);
        Terms t = terms_at(m, v->time, y, r, dr, ddr, x);
        write_outputs(io, &t, y - r, x);
        *m = saved;
        m->last_valid = 0;
        return;
    }
    Terms t = terms_at(m, v->time, y, r, dr, ddr, x);
    m->last_valid = 1;
    m->last_y = y;
    m->last_r = r;
    m->last_dr = dr;
    m->last_ddr = ddr;
    m->last_terms = t;
    write_outputs(io, &t, y - r, x);
}

/* advance with the safeguards that use the measured torque (NesoAtsmcModel._advance_paired) */
static void advance_paired(Controller *m, double time, double h, double y, double r, double dr, double ddr,
                           double tau) {
    Observer *o = &m->observer;
    double x[3], stale = 0.0;
    int has_prev = m->pair_has_prev != 0.0;
    m->last_valid = 0;
    if (has_prev) {
        if (m->predict_held) {
            double r_new;
            stale = predicted_terms(m, time, m->pair_prev_r, m->pair_prev_dr, m->pair_prev_ddr,
                                    x, &r_new).u;
        } else {
            stale = terms_at(m, time, m->pair_prev_y, m->pair_prev_r, m->pair_prev_dr,
                             m->pair_prev_ddr, x).u;
        }
    }
    Terms t = terms_at(m, time, y, r, dr, ddr, x);
    double command = t.u;
    if (!has_prev)
        stale = command;
    double gap = pair_observe(m, tau, command, stale);
    double u_obs = command;
    if (m->pair_delay == 0.0) {
        u_obs = tau;
    } else if (m->pair_delay == 1.0) {
        u_obs = pair_forward_guess(m, tau, command, stale);
        if (m->back_valid != 0.0 && m->use_measured_torque) { /* redo the last step */
            o->x1 = m->back_x1;
            o->x2 = m->back_x2;
            o->x3 = m->back_x3;
            o->h_last = m->back_h_last;
            observer_advance(o, m->back_h, m->back_y, tau);
            t = terms_at(m, time, y, r, dr, ddr, x);
        }
    }
    m->shortfall = m->anti_windup ? gap : 0.0;
    LAW_ADVANCE[m->law - 1](m, h, &t);
    m->pair_prev_y = y;
    m->pair_prev_r = r;
    m->pair_prev_dr = dr;
    m->pair_prev_ddr = ddr;
    m->pair_prev_command = command;
    m->pair_prev_stale = stale;
    m->pair_has_prev = 1.0;
    m->back_valid = 1.0;
    m->back_x1 = o->x1;
    m->back_x2 = o->x2;
    m->back_x3 = o->x3;
    m->back_h_last = o->h_last;
    m->back_y = y;
    m->back_h = h;
    observer_advance(o, h, y, m->use_measured_torque ? u_obs : command);
}

int model_advance(const Values *v, void *state, double time, double step, Message *error) {
    (void)error;
    Controller *m = state;
    const double *io = v->real;
    double y = io[VR_y], r = io[VR_r], dr = io[VR_dr], ddr = io[VR_ddr], x[3];
    Terms t;
    if (m->awaiting_first_step) {
        initialize(m, y, 0);
        m->awaiting_first_step = 0;
    }
    if (restart_due(m, y))
        initialize(m, y, 1);
    profile_start(m, time, y - r, m->observer.x2 - dr);
    if (m->pairing_on && !m->continuous) {
        advance_paired(m, time, step, y, r, dr, ddr, io[VR_tau_applied]);
        return 0;
    }
    if (m->last_valid && m->last_y == y && m->last_r == r && m->last_dr == dr && m->last_ddr == ddr) {
        t = m->last_terms;
    } else {
        t = terms_at(m, time, y, r, dr, ddr, x);
    }
    m->last_valid = 0; /* the state changes below */
    m->shortfall = 0.0;
    if (m->continuous) {
        advance_continuous(m, step, v);
        return 0;
    }
    LAW_ADVANCE[m->law - 1](m, step, &t);
    observer_advance(&m->observer, step, y, t.u);
    return 0;
}

/* No output derivative is known (MAX_OUTPUT_DERIVATIVE_ORDER 0: the glue never asks). */
int model_output_derivative(const Values *v, void *state, int vr, int order, double *value,
                            Message *error) {
    (void)v;
    (void)state;
    (void)vr;
    (void)order;
    (void)value;
    message_append(error, "the controller knows no output derivative");
    return -1;
}

void model_state_restored(void *state) { ((Controller *)state)->last_valid = 0; }
