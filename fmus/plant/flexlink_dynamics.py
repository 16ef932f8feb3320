"""Equations of the single flexible-link manipulator (pure Python, standard library only).

An assumed-modes Euler-Bernoulli link clamped at a rigid hub, in a horizontal plane, with 1 to
3 clamped-free modes, a tip mass, modal damping, hub friction, a non-symmetric input
saturation the controller does not know, the paper's disturbance applied through M_r* and an
extra torque input; integrated across a communication step by RK4 or Dormand-Prince 5(4).
``PARAMETERS`` declares the model's parameters once, ``INTEGRATOR_PARAMETERS`` those of the
integration. Shipped inside FlexibleLinkPlant.fmu; the adapter and the tests call it directly.
Equations of motion, the closed-form mass matrix inverse and validity: docs/model.md.

State vector (a flat list, length 2 + 2 N): [theta, dtheta, delta_1..delta_N, ddelta_1..ddelta_N].
"""

from __future__ import annotations

import math

import flexcosim_parameters as declared
from flexcosim_parameters import CrossRule, Parameter, enumeration, nonnegative, positive

# Roots of 1 + cos(b) cosh(b) = 0 (clamped-free beam) (docs/model.md).
MODE_ROOTS = (1.8751040687, 4.6940911330, 7.8547574382)

def _bounded(name: str, default: float, unit: str, description: str, bound: float) -> Parameter:
    """A Real parameter in [-bound, bound]: beyond, the first step is not finite (docs/model.md)."""
    return Parameter(name, default, unit, description, minimum=-bound, maximum=bound)


#: The model's parameters. Defaults: the "paper scale" plant of docs/model.md with Example 1's
#: scenario, so that the FMU used as it is is the plant of the paper's Example 1.
PARAMETERS: tuple[Parameter, ...] = (
    positive("J_hub", 0.1, "kg.m2", "Hub inertia"),
    positive("L", 1.0, "m", "Link length"),
    positive("rho", 0.2, "kg/m", "Link mass per unit length"),
    positive("EI", 1.0, "N.m2", "Link flexural rigidity"),
    nonnegative("m_tip", 0.0, "kg", "Point mass (payload) at the tip"),
    Parameter("n_modes", 2, "1", "Number of assumed modes (1..3)", type="Integer", minimum=1,
              maximum=3),
    Parameter("zeta", 0.01, "1", "Modal damping ratio (structural damping: 0..1)", minimum=0.0,
              maximum=1.0),
    nonnegative("b_hub", 0.0, "N.m.s/rad", "Viscous hub friction"),
    _bounded("tau_min", -10.5, "N.m", "Lower saturation bound of the actuator", 1e6),
    _bounded("tau_max", 10.0, "N.m", "Upper saturation bound of the actuator", 1e6),
    _bounded("d_cos", 0.1, "rad/s2", "Amplitude of d_cos cos(d_omega t)", 1e3),
    _bounded("d_sin", 0.3, "rad/s2", "Amplitude of d_sin sin(theta)", 1e3),
    _bounded("d_omega", 1.0, "rad/s", "Disturbance frequency", 1e3),
    _bounded("theta0", 1.0, "rad", "Initial hub angle", 1e3),
    _bounded("dtheta0", 1.0, "rad/s", "Initial hub angular velocity", 1e3),
)

#: Conditions on several parameters.
RULES: tuple[CrossRule, ...] = (
    CrossRule(("tau_min", "tau_max"), "tau_min < tau_max", "tau_min < tau_max"),
)

#: Default internal step of the RK4 integrator [s]; its accuracy: docs/model.md, "Integration".
DEFAULT_MAX_INTERNAL_STEP = 2e-3

#: The parameters of the integration across a communication step.
INTEGRATOR_PARAMETERS: tuple[Parameter, ...] = (
    enumeration("integrator", 1, "Integration method across a communication step",
                (("rk4", "RK4"), ("dopri5", "Dormand-Prince 5(4)"))),
    positive("max_internal_step", DEFAULT_MAX_INTERNAL_STEP, "s",
             "Largest internal integration step (RK4 substep; cap of the adaptive step)"),
    positive("rtol", 1e-8, "1", "Relative tolerance of the adaptive integrator"),
    positive("atol", 1e-10, "1", "Absolute tolerance of the adaptive integrator"),
)

#: RK4's largest stable |lambda h| on the negative real axis is 2.78; the fastest rate is
#: bounded from above by the clamped mode's frequency (the hub coupling raises it by < 1 %)
#: and by b_hub / J_hub, hence a margin.
RK4_STABILITY_LIMIT = 2.0


#: An upper bound [1/s] of the plant's fastest eigenvalue at rest (zeta <= 1): the clamped
#: mode's frequency or b_hub / J_hub, as a rule expression (flexcosim_parameters.CrossRule).
FASTEST_RATE = "max((MODE_ROOTS[int(n_modes) - 1] / L) ** 2 * sqrt(EI / rho), b_hub / J_hub)"


#: Conditions between the integration and the model.
INTEGRATOR_RULES: tuple[CrossRule, ...] = (
    CrossRule(("max_internal_step", "integrator", "EI", "rho", "L", "n_modes", "b_hub", "J_hub"),
              f"integrator != 1 or max_internal_step * {FASTEST_RATE} <= RK4_STABILITY_LIMIT",
              f"RK4 (integrator 1) needs max_internal_step * (the plant's fastest rate: mode "
              f"frequency or b_hub / J_hub) <= {RK4_STABILITY_LIMIT}",
              {"MODE_ROOTS": MODE_ROOTS, "RK4_STABILITY_LIMIT": RK4_STABILITY_LIMIT}),
)

DEFAULT_PARAMETERS: dict[str, float] = declared.defaults(PARAMETERS)

#: The plant's outputs, in the order of output_values() and of the FMU's declaration.
OUTPUT_NAMES = ("theta", "dtheta", "ddtheta", "tip_deflection", "tip_angle", "tau_applied",
                "tau_total", "Omega", "energy", "power_dissipated")


def validate_parameters(values: dict[str, float]) -> list[str]:
    """One message per bad model parameter, naming it, its value and what is allowed."""
    return declared.validate(PARAMETERS, values, RULES, "FlexibleLinkPlant model")


def dot(u: list[float], v: list[float]) -> float:
    """sum_i u_i v_i, added left to right from 0.0, as the C twin does (fmus/native/plant.c).

    Not ``sum()``: from Python 3.12 it adds floats with compensation, so its last bit depends
    on the interpreter (docs/model.md#integration-across-a-communication-step).
    """
    total = 0.0
    for ui, vi in zip(u, v):
        total += ui * vi
    return total


def mode_shape_at_tip(i: int) -> float:
    """phi_i(L) for the clamped-free mode i (0-based): 2 (-1)^i, closed form (docs/model.md)."""
    return 2.0 if i % 2 == 0 else -2.0


class FlexibleLinkModel:
    """The flexible-link plant for one parameter set: derivatives, outputs and energy.

    ``values`` holds the parameters of ``DEFAULT_PARAMETERS`` (missing ones take the default).
    The constructor raises ``ValueError`` with every problem of ``validate_parameters``.
    """

    __slots__ = (
        "J_t",
        "a",
        "b_hub",
        "c",
        "cd",
        "ck",
        "d_cos",
        "d_omega",
        "d_sin",
        "dmp",
        "dtheta0",
        "g0",
        "h",
        "hMh",
        "k",
        "length",
        "m_tip",
        "mr0",
        "n",
        "omega_clamped",
        "phi_tip",
        "sm_den",
        "tau_max",
        "tau_min",
        "theta0",
    )

    def __init__(self, values: dict[str, float] | None = None) -> None:
        p = declared.checked_values(PARAMETERS, values or {}, RULES, "FlexibleLinkPlant model")
        n = int(p["n_modes"])
        length, rho, ei = p["L"], p["rho"], p["EI"]
        m_tip, zeta = p["m_tip"], p["zeta"]
        self.n = n
        self.length = length
        self.tau_min, self.tau_max = p["tau_min"], p["tau_max"]
        self.d_cos, self.d_sin, self.d_omega = p["d_cos"], p["d_sin"], p["d_omega"]
        self.b_hub = p["b_hub"]
        self.theta0, self.dtheta0 = p["theta0"], p["dtheta0"]
        self.J_t = p["J_hub"] + rho * length**3 / 3.0 + m_tip * length**2
        self.a = rho * length                      # diagonal part of M
        self.m_tip = m_tip                         # rank-one part of M: m_tip phi_tip phi_tip'
        self.phi_tip = [mode_shape_at_tip(i) for i in range(n)]
        self.omega_clamped = [
            (MODE_ROOTS[i] / length) ** 2 * math.sqrt(ei / rho) for i in range(n)
        ]
        self.h = [
            rho * 2.0 * length**2 / MODE_ROOTS[i] ** 2 + m_tip * length * self.phi_tip[i]
            for i in range(n)
        ]
        self.k = [w * w * self.a for w in self.omega_clamped]
        self.dmp = [2.0 * zeta * w * self.a for w in self.omega_clamped]
        self.sm_den = self.a + m_tip * dot(self.phi_tip, self.phi_tip)
        self.c = self.solve_mass(self.h)           # M^-1 h, constant
        self.hMh = dot(self.h, self.c)
        self.mr0 = self.J_t - self.hMh             # M_r*(0)
        self.g0 = 1.0 / self.mr0
        self.ck = [ci * ki for ci, ki in zip(self.c, self.k)]
        self.cd = [ci * di for ci, di in zip(self.c, self.dmp)]

    # -- linear algebra in closed form ------------------------------------------------------
    def solve_mass(self, v: list[float]) -> list[float]:
        """M^-1 v for M = a I + m_tip phi_tip phi_tip' (Sherman-Morrison)."""
        m = self.m_tip
        if m == 0.0:
            inv_a = 1.0 / self.a
            return [vi * inv_a for vi in v]
        uv = dot(self.phi_tip, v)
        corr = m * uv / self.sm_den
        inv_a = 1.0 / self.a
        return [(vi - corr * ui) * inv_a for vi, ui in zip(v, self.phi_tip)]

    def mass_times(self, v: list[float]) -> list[float]:
        """M v."""
        m = self.m_tip
        a = self.a
        if m == 0.0:
            return [a * vi for vi in v]
        uv = m * dot(self.phi_tip, v)
        return [a * vi + uv * ui for vi, ui in zip(v, self.phi_tip)]

    # -- the model ---------------------------------------------------------------------------
    def initial_state(self) -> list[float]:
        """x(0): theta0, dtheta0, undeflected and at rest (the example scenarios)."""
        return [self.theta0, self.dtheta0] + [0.0] * (2 * self.n)

    def saturate(self, tau: float) -> float:
        """sat(tau): clip to [tau_min, tau_max] (non-symmetric, eq. 2 of the paper)."""
        if tau > self.tau_max:
            return self.tau_max
        if tau < self.tau_min:
            return self.tau_min
        return tau

    def disturbance(self, t: float, theta: float) -> float:
        """d(theta, t) = d_cos cos(d_omega t) + d_sin sin(theta), an acceleration [rad/s2]."""
        return self.d_cos * math.cos(self.d_omega * t) + self.d_sin * math.sin(theta)

    def reduced_inertia(self, delta: list[float]) -> float:
        """M_r*(delta) = J_t + delta' M delta - h' M^-1 h."""
        md = self.mass_times(delta)
        return self.J_t + dot(delta, md) - self.hMh

    def derivatives(self, t: float, x: list[float], tau: float, tau_ext: float) -> list[float]:
        """dx/dt for the commanded torque tau (saturated here) and the extra torque tau_ext."""
        return self.derivatives_applied(t, x, self.saturate(tau), tau_ext)

    def derivatives_applied(
        self, t: float, x: list[float], tau_applied: float, tau_ext: float
    ) -> list[float]:
        """dx/dt for an already saturated torque (the integrators call this: saturate once).

        The hot path of every co-simulation: written out with precomputed products
        (``ck = c K``, ``cd = c D``) and sums over the N <= 3 modes, no helper calls.
        """
        n = self.n
        w = x[1]
        delta = x[2:2 + n]
        ddelta = x[2 + n:]
        a = self.a
        m = self.m_tip
        d_dot_d = 0.0
        dd_dot_d = 0.0
        hd = 0.0
        elastic = 0.0
        for di, vi, hi, cki, cdi in zip(delta, ddelta, self.h, self.ck, self.cd):
            d_dot_d += di * di
            dd_dot_d += vi * di
            hd += hi * di
            elastic += cki * di + cdi * vi
        if m != 0.0:
            u = self.phi_tip
            ud = dot(u, delta)
            uv = dot(u, ddelta)
            dmd = a * d_dot_d + m * ud * ud
            vmd = a * dd_dot_d + m * uv * ud
        else:
            dmd = a * d_dot_d
            vmd = a * dd_dot_d
        mr = self.mr0 + dmd
        tau_total = tau_applied + tau_ext + mr * (
            self.d_cos * math.cos(self.d_omega * t) + self.d_sin * math.sin(x[0])
        )
        ddtheta = (tau_total - (2.0 * vmd + self.b_hub + w * hd) * w + elastic) / mr
        # d'' = -c theta'' + theta'^2 d - M^-1 (D d' + K d)
        rhs = [dmp * vi + k * di for dmp, vi, k, di in zip(self.dmp, ddelta, self.k, delta)]
        w2 = w * w
        inv_a = 1.0 / a
        if m != 0.0:
            corr = m * dot(self.phi_tip, rhs) / self.sm_den
            rhs = [ri - corr * ui for ri, ui in zip(rhs, self.phi_tip)]
        out = [w, ddtheta]
        out.extend(ddelta)
        out.extend([w2 * di - ci * ddtheta - ri * inv_a
                    for di, ci, ri in zip(delta, self.c, rhs)])
        return out

    def tip_deflection(self, x: list[float]) -> float:
        """w(L, t) = sum phi_i(L) delta_i [m]."""
        n = self.n
        return dot(self.phi_tip, x[2:2 + n])

    def energy(self, x: list[float]) -> float:
        """E = 1/2 (J_t + d'Md) w^2 + w h'd' + 1/2 d''M d' + 1/2 d'K d [J] (docs/model.md)."""
        n = self.n
        w = x[1]
        delta = x[2:2 + n]
        ddelta = x[2 + n:]
        a = self.a
        dmd = a * dot(delta, delta)
        vmv = a * dot(ddelta, ddelta)
        if self.m_tip != 0.0:
            ud = dot(self.phi_tip, delta)
            uv = dot(self.phi_tip, ddelta)
            dmd += self.m_tip * ud * ud
            vmv += self.m_tip * uv * uv
        return (
            0.5 * (self.J_t + dmd) * w * w
            + w * dot(self.h, ddelta)
            + 0.5 * vmv
            + 0.5 * dot([ki * di for ki, di in zip(self.k, delta)], delta)
        )

    def power_dissipated(self, x: list[float]) -> float:
        """Dissipation b_hub w^2 + d''D d' [W]: dE/dt = w tau_total - power_dissipated."""
        w = x[1]
        ddelta = x[2 + self.n:]
        return self.b_hub * w * w + dot([di * vi for di, vi in zip(self.dmp, ddelta)], ddelta)

    def outputs(self, t: float, x: list[float], tau: float, tau_ext: float) -> dict[str, float]:
        """Every output of the FMU at (t, x) with the current inputs, by name (OUTPUT_NAMES)."""
        return dict(zip(OUTPUT_NAMES, self.output_values(t, x, tau, tau_ext)))

    def output_values(self, t: float, x: list[float], tau: float, tau_ext: float) -> tuple:
        """The outputs of ``OUTPUT_NAMES`` at (t, x) with the current inputs, in that order."""
        return self.outputs_and_derivatives(t, x, tau, tau_ext)[0]

    def outputs_and_derivatives(self, t: float, x: list[float], tau: float,
                                tau_ext: float) -> tuple[tuple, list[float]]:
        """(output_values(...), derivatives(...)) at (t, x): the derivative is computed for
        ddtheta anyway, and it is RK4's first stage if the step starts from here with the same
        inputs (rk4_advance's ``k1``), which is how a Gauss-Seidel master proceeds.

        ``Omega = theta'' - g0 sat(tau)``: the lumped disturbance the observer estimates.
        Energy, dissipation, tip deflection and M_r* come from one pass over the modes (this
        runs once per communication step, so it is written out like the derivatives).
        """
        tau_applied = self.saturate(tau)
        derivative = self.derivatives_applied(t, x, tau_applied, tau_ext)
        ddtheta = derivative[1]
        n = self.n
        w = x[1]
        a = self.a
        d_dot_d = v_dot_v = hv = elastic = dissipated = tip = ud = uv = 0.0
        for i in range(n):
            di = x[2 + i]
            vi = x[2 + n + i]
            ui = self.phi_tip[i]
            d_dot_d += di * di
            v_dot_v += vi * vi
            hv += self.h[i] * vi
            elastic += self.k[i] * di * di
            dissipated += self.dmp[i] * vi * vi
            tip += ui * di
            ud += ui * di
            uv += ui * vi
        m = self.m_tip
        dmd = a * d_dot_d + m * ud * ud
        vmv = a * v_dot_v + m * uv * uv
        tau_total = tau_applied + tau_ext + (self.mr0 + dmd) * self.disturbance(t, x[0])
        return (
            x[0],                                       # theta
            w,                                          # dtheta
            ddtheta,                                    # ddtheta
            tip,                                        # tip_deflection
            x[0] + tip / self.length,                   # tip_angle
            tau_applied,                                # tau_applied
            tau_total,                                  # tau_total
            ddtheta - self.g0 * tau_applied,            # Omega
            0.5 * (self.J_t + dmd) * w * w + w * hv + 0.5 * vmv + 0.5 * elastic,  # energy
            self.b_hub * w * w + dissipated,            # power_dissipated
        ), derivative


# -- integration across one communication step ------------------------------------------------

def rk4_advance(
    model: FlexibleLinkModel,
    t: float,
    x: list[float],
    step: float,
    tau: float,
    tau_ext: float,
    max_internal_step: float,
    k1: list[float] | None = None,
) -> list[float]:
    """Advance x from t to t + step with classical RK4, inputs held (zero-order hold).

    The step is split into ``ceil(step / max_internal_step)`` equal substeps, so any
    communication step works and the last substep ends exactly at t + step. The substep time
    is computed as ``t + k * hs`` (never accumulated), so no drift builds up. ``k1``, if
    given, is the derivative at (t, x) with these inputs, already computed by the caller.
    """
    tau_applied = model.saturate(tau)
    n_sub = max(1, math.ceil(step / max_internal_step - 1e-12))
    hs = step / n_sub
    half = 0.5 * hs
    h6 = hs / 6.0
    f = model.derivatives_applied
    for k in range(n_sub):
        tk = t + k * hs
        if k1 is None or k:
            k1 = f(tk, x, tau_applied, tau_ext)
        k2 = f(tk + half, [xi + half * ki for xi, ki in zip(x, k1)], tau_applied, tau_ext)
        k3 = f(tk + half, [xi + half * ki for xi, ki in zip(x, k2)], tau_applied, tau_ext)
        k4 = f(tk + hs, [xi + hs * ki for xi, ki in zip(x, k3)], tau_applied, tau_ext)
        x = [xi + h6 * (a + 2.0 * (b + c) + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
    return x


# Dormand-Prince 5(4) tableau (Hairer, Norsett & Wanner, Solving ODEs I, table 5.2).
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
# error coefficients b - b_hat
_E1, _E3, _E4, _E5, _E6, _E7 = (
    71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40,
)


def _dopri5_step(f, tc: float, x: list[float], hh: float, k1: list[float], tau_applied: float,
                 tau_ext: float) -> tuple[list[float], tuple[list[float], ...]]:
    """One Dormand-Prince 5(4) step of length hh from (tc, x) with first stage k1: the
    fifth-order solution and the stages k1, k3..k7 (k7 = f at the solution) of its error."""
    rng = range(len(x))
    y2 = [x[i] + hh * _A21 * k1[i] for i in rng]
    k2 = f(tc + hh / 5, y2, tau_applied, tau_ext)
    y3 = [x[i] + hh * (_A31 * k1[i] + _A32 * k2[i]) for i in rng]
    k3 = f(tc + 3 * hh / 10, y3, tau_applied, tau_ext)
    y4 = [x[i] + hh * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i]) for i in rng]
    k4 = f(tc + 4 * hh / 5, y4, tau_applied, tau_ext)
    y5 = [
        x[i] + hh * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i])
        for i in rng
    ]
    k5 = f(tc + 8 * hh / 9, y5, tau_applied, tau_ext)
    y6 = [
        x[i] + hh * (_A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i]
                     + _A65 * k5[i])
        for i in rng
    ]
    k6 = f(tc + hh, y6, tau_applied, tau_ext)
    xn = [
        x[i] + hh * (_B1 * k1[i] + _B3 * k3[i] + _B4 * k4[i] + _B5 * k5[i] + _B6 * k6[i])
        for i in rng
    ]
    k7 = f(tc + hh, xn, tau_applied, tau_ext)
    return xn, (k1, k3, k4, k5, k6, k7)


def _dopri5_error(hh: float, stages: tuple[list[float], ...], x: list[float], xn: list[float],
                  rtol: float, atol: float) -> float:
    """The step's error estimate in the max norm scaled by atol + rtol max(|x|, |xn|)."""
    k1, k3, k4, k5, k6, k7 = stages
    err = 0.0
    for i in range(len(x)):
        ei = hh * (_E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i]
                   + _E7 * k7[i])
        sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
        r = abs(ei) / sc
        if r > err:
            err = r
    return err


def dopri5_advance(
    model: FlexibleLinkModel,
    t: float,
    x: list[float],
    step: float,
    tau: float,
    tau_ext: float,
    rtol: float,
    atol: float,
    h_try: float,
    max_internal_step: float,
) -> tuple[list[float], float]:
    """Advance x from t to t + step with adaptive Dormand-Prince 5(4); returns (x, h_next).

    Error per step is controlled in the max norm scaled by ``atol + rtol |x|`` with the usual
    step-size controller (safety 0.9, factor limits 0.2..5). ``h_try`` is the step proposed by
    the previous call (part of the FMU state, so that a restored state reproduces a run bit for
    bit); internal steps never exceed ``max_internal_step`` and the last one is cut to end
    exactly at t + step.
    """
    tau_applied = model.saturate(tau)
    f = model.derivatives_applied
    t_end = t + step
    h = min(h_try if h_try > 0.0 else step, max_internal_step, step)
    tc = t
    k1 = f(tc, x, tau_applied, tau_ext)
    h_next = h
    for _ in range(1_000_000):
        remaining = t_end - tc
        if remaining <= 1e-15 * max(1.0, abs(t_end)):
            break
        last = h >= remaining
        hh = remaining if last else h
        xn, stages = _dopri5_step(f, tc, x, hh, k1, tau_applied, tau_ext)
        err = _dopri5_error(hh, stages, x, xn, rtol, atol)
        if err != err:  # NaN: the state blew up
            raise ArithmeticError(f"non-finite state in the adaptive integrator at t = {tc}")
        factor = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        if err <= 1.0:
            tc = t_end if last else tc + hh
            x = xn
            k1 = stages[-1]  # first-same-as-last
            if not last:
                h = min(hh * factor, max_internal_step)
                h_next = h
            else:
                # keep the controller's proposal, not the truncated last step
                h_next = min(max(h, hh) * (factor if hh >= h else 1.0), max_internal_step)
        else:
            h = hh * max(0.2, factor)
            if h < 1e-14 * max(1.0, abs(tc)):
                raise ArithmeticError(f"step size underflow in the adaptive integrator at t = {tc}")
    return x, h_next


def symmetric_eigenvalues(matrix: list[list[float]]) -> list[float]:
    """Eigenvalues of a small symmetric matrix by cyclic Jacobi rotations, ascending."""
    a = [row[:] for row in matrix]
    n = len(a)
    for _ in range(100):
        off = diagonal = 0.0
        for i in range(n):
            for j in range(n):
                if i != j:
                    off += a[i][j] ** 2
            diagonal += a[i][i] ** 2
        if off < 1e-30 * max(1e-300, diagonal):
            break
        for p in range(n):
            for q in range(p + 1, n):
                if a[p][q] == 0.0:
                    continue
                theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akq = a[k][p], a[k][q]
                    a[k][p], a[k][q] = c * akp - s * akq, s * akp + c * akq
                for k in range(n):
                    apk, aqk = a[p][k], a[q][k]
                    a[p][k], a[q][k] = c * apk - s * aqk, s * apk + c * aqk
    return sorted(a[i][i] for i in range(n))


def linearised_frequencies(model: FlexibleLinkModel) -> list[float]:
    """Natural frequencies [rad/s] of the hub-plus-link system linearised at rest, hub free.

    With theta free, the hub row gives theta'' = -h'd''/J_t, so the modes obey
    (M - h h'/J_t) d'' + K d = 0. The symmetric form K^-1/2 (M - h h'/J_t) K^-1/2 has
    eigenvalues 1/w^2. For the default plant this gives 10.05 and 49.68 rad/s (docs/model.md).
    """
    n = model.n
    mass = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            m_ij = (model.a if i == j else 0.0) + model.m_tip * model.phi_tip[i] * model.phi_tip[j]
            mass[i][j] = m_ij - model.h[i] * model.h[j] / model.J_t
    scale = [1.0 / math.sqrt(k) for k in model.k]
    sym = [[scale[i] * mass[i][j] * scale[j] for j in range(n)] for i in range(n)]
    return sorted(1.0 / math.sqrt(mu) for mu in symmetric_eigenvalues(sym))
