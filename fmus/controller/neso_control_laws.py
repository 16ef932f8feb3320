"""The five control laws of the NESO-ATSMC controller, one class each, and their registry.

Pure Python (standard library only), shipped inside NesoAtsmcController.fmu. Every law has
the same interface: ``output`` gives (u, s, adaptive gain) at a communication point from the
errors and the observer's estimates and keeps the terms its ``advance`` needs; ``advance(h)``
integrates the law's own state across the step with those terms held (rectangle rule, the
zero-order hold of its inputs). Equations, readings of the paper and tuning: docs/controller.md
(one section per law).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import neso_observer


def sgn(x: float) -> float:
    """sgn x with sgn 0 = 0."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


def spow(x: float, a: float) -> float:
    """|x|^a sgn x (the real odd root for a = q/p)."""
    if x > 0.0:
        return x**a
    if x < 0.0:
        return -((-x) ** a)
    return 0.0


class ControlLaw:
    """The interface of a law. ``p``: every controller parameter by name, as floats.

    ``STATE_KEYS``: the names of the law's own state (get_state/set_state); ``reset`` sets
    the initial state from the parameters.
    """

    STATE_KEYS: tuple[str, ...] = ()

    def __init__(self, p: Mapping[str, float]) -> None:
        self.g0 = p["g0"]
        self.qp = p["q"] / p["p"]
        self.reset(p)

    def reset(self, p: Mapping[str, float]) -> None:
        """The initial state (none for a static law)."""

    def output(self, y: float, r: float, dr: float, ddr: float,
               x1: float, x2: float, x3: float) -> tuple[float, float, float]:
        """(u, s, adaptive gain) at the point; keeps the terms ``advance`` needs."""
        raise NotImplementedError

    def advance(self, h: float, shortfall: float) -> None:
        """Integrate the law's state across h with the terms of the last ``output``;
        ``shortfall``: u - tau_applied of the command the measured torque answers, 0 when
        the actuator delivers it or anti-windup is off (neso_atsmc_laws pairs them)."""

    #: whether the law offers the continuous reading (its states' rates, ``rates``): the
    #: laws whose right-hand sides are continuous (docs/cosimulation.md#controller-reading)
    CONTINUOUS = False

    def rates(self, y: float, r: float, dr: float, ddr: float, u: float) -> tuple[float, ...]:
        """The continuous reading: d/dt of the law's state (STATE_KEYS order) with the terms
        of the last ``output`` (which gave u)."""
        return ()

    def get_state(self) -> dict[str, float]:
        """The law's state as floats, keys STATE_KEYS."""
        return {key: getattr(self, key) for key in self.STATE_KEYS}

    def set_state(self, state: Mapping[str, float]) -> None:
        """Restore a state of get_state()."""
        for key in self.STATE_KEYS:
            setattr(self, key, float(state[key]))


class Safeguards:
    """The safeguards of laws 1 and 2, each off by default (docs/robustness.md#safeguards).

    Anti-windup: while the measured applied torque falls short of the command it answers
    (``shortfall`` != 0, paired by neso_atsmc_laws), an integrator is not advanced in the
    direction that widens the shortfall (conditional integration) and the adaptation is
    frozen. Projection (``theta_hat_max`` > 0) keeps theta_hat <= theta_hat_max; leakage
    (``sigma`` > 0) pulls it back to theta_hat0.
    """

    def __init__(self, p: Mapping[str, float]) -> None:
        self.theta_hat_max = p["theta_hat_max"]
        self.sigma = p["sigma"]
        self.theta_hat0 = p["theta_hat0"]
        self.shortfall = 0.0

    def measure(self, shortfall: float) -> None:
        """The step's shortfall u - tau_applied (0 without anti-windup or when they agree)."""
        self.shortfall = shortfall

    def allows(self, effect_on_u: float) -> bool:
        """Whether an integrator whose increment moves u by ``effect_on_u`` may advance."""
        return not self.shortfall * effect_on_u > 0.0

    def adapt(self, theta_hat: float, increment: float, h: float) -> float:
        """theta_hat after one step of its adaptation law (``increment``) and the safeguards."""
        if self.shortfall != 0.0:
            increment = 0.0
        if self.sigma > 0.0:
            theta_hat -= h * self.sigma * (theta_hat - self.theta_hat0)
        theta_hat += increment
        if self.theta_hat_max > 0.0 and theta_hat > self.theta_hat_max:
            theta_hat = self.theta_hat_max
        return theta_hat


def sat(x: float) -> float:
    """x clipped to [-1, 1] (the boundary layer's replacement of sgn)."""
    return -1.0 if x < -1.0 else 1.0 if x > 1.0 else x


class Atsmc(ControlLaw):
    """Law 1: adaptive integral terminal sliding mode control, eqs. (12), (16), (17)."""

    STATE_KEYS = ("theta_hat", "int_s", "int_sgn_s")

    def __init__(self, p: Mapping[str, float]) -> None:
        super().__init__(p)
        self.lam = p["lambda"]
        self.inv_lam_g0 = 1.0 / (p["lambda"] * p["g0"])
        self.beta1, self.beta2 = p["beta1"], p["beta2"]
        self.K, self.z, self.eta, self.zeta = p["K"], p["z"], p["eta"], p["zeta"]
        self.relay_eps, self.sign_layer = p["l1_relay_eps"], p["l1_sign_layer"]
        self.guard = Safeguards(p)
        self.s = self.integrand = self.sg = self.u = 0.0

    def reset(self, p: Mapping[str, float]) -> None:
        self.theta_hat = p["theta_hat0"]
        self.int_s = 0.0
        self.int_sgn_s = 0.0

    def output(self, y: float, r: float, dr: float, ddr: float,
               x1: float, x2: float, x3: float) -> tuple[float, float, float]:
        e1 = y - r
        e2 = x2 - dr
        if self.relay_eps > 0.0:  # boundary layer: the near-relay terms linear near 0
            integrand = (self.beta2 * neso_observer.fal(e2, self.qp, self.relay_eps)
                         + self.beta1 * neso_observer.fal(e1, self.qp, self.relay_eps))
        else:
            integrand = self.beta2 * spow(e2, self.qp) + self.beta1 * spow(e1, self.qp)
        s = self.lam * e2 + self.int_s
        sg = sat(s / self.sign_layer) if self.sign_layer > 0.0 else sgn(s)
        u = -self.inv_lam_g0 * (
            self.lam * (x3 - ddr) + integrand + self.theta_hat * sg
            + self.K * abs(s) ** self.z * sg + self.eta * self.int_sgn_s
        )
        self.s, self.integrand, self.sg, self.u = s, integrand, sg, u
        return u, s, self.theta_hat

    def advance(self, h: float, shortfall: float) -> None:
        guard = self.guard
        guard.measure(shortfall)
        if guard.allows(-self.integrand):  # int_s raises s, which lowers u
            self.int_s += h * self.integrand
        if guard.allows(-self.sg):
            self.int_sgn_s += h * self.sg
        self.theta_hat = guard.adapt(self.theta_hat, h * self.zeta * abs(self.s), h)


class ChatteringFreeAtsmc(ControlLaw):
    """Law 2: chattering-free integral ATSMC, eqs. (27)-(33); u = u_eq + u_s, u_s a state."""

    STATE_KEYS = ("theta_hat", "int_F_e1", "u_s", "u_s_started")

    def __init__(self, p: Mapping[str, float]) -> None:
        super().__init__(p)
        self.kp, self.ki, self.kd = p["kp"], p["ki"], p["kd"]
        self.kd_g0 = p["kd"] * p["g0"]
        self.m1, self.m2, self.alpha = p["m1"], p["m2"], p["alpha"]
        self.inv_ell = 1.0 / p["ell"]
        self.b, self.cf_eps, self.cf_u0 = p["b"], p["cf_eps"], p["cf_u0"]
        self.guard = Safeguards(p)
        self.f1 = self.u_s_held = self.u = 0.0

    def reset(self, p: Mapping[str, float]) -> None:
        self.theta_hat = p["theta_hat0"]
        self.int_F_e1 = 0.0
        self.u_s = 0.0
        self.u_s_started = 0.0  # u_s is set at the first step so that u(t0) = cf_u0

    def output(self, y: float, r: float, dr: float, ddr: float,
               x1: float, x2: float, x3: float) -> tuple[float, float, float]:
        e1 = y - r
        e2 = x2 - dr
        f1 = neso_observer.fal(e1, self.qp, self.cf_eps)
        s = self.kp * e1 + self.ki * self.int_F_e1 + self.kd * e2
        u_eq = -(self.kp * e2 + self.ki * f1 + self.kd * (x3 - ddr)) / self.kd_g0
        u_s = self.u_s if self.u_s_started else self.cf_u0 - u_eq
        self.f1, self.u_s_held, self.u = f1, u_s, u_eq + u_s
        return self.u, s, self.theta_hat

    def advance(self, h: float, shortfall: float) -> None:
        guard = self.guard
        guard.measure(shortfall)
        u_s = self.u_s_held
        sdot = self.kd_g0 * u_s                       # s'_hat
        self.int_F_e1 += h * self.f1  # in s only: u_eq and u_s do not depend on it
        if u_s != 0.0:
            push = (self.theta_hat + self.m2 * abs(sdot) ** self.alpha) / self.kd_g0
            new = (u_s - h * push * sgn(u_s)) / (1.0 + h * (self.b + self.m1))
            u_s = 0.0 if new * u_s <= 0.0 else new
        self.theta_hat = guard.adapt(self.theta_hat, h * abs(sdot) * self.inv_ell, h)
        self.u_s = u_s
        self.u_s_started = 1.0


class SuperTwistingTsmc(ControlLaw):
    """Law 3: adaptive super-twisting terminal SMC, a reconstruction of the paper's ref. [1]."""

    STATE_KEYS = ("st_w", "st_a")

    def __init__(self, p: Mapping[str, float]) -> None:
        super().__init__(p)
        self.st_c = p["st_c"]
        self.st_gamma = p["st_p"] / p["st_q"]
        self.st_a_min, self.st_omega = p["st_a_min"], p["st_omega"]
        self.st_mu, self.st_eps = p["st_mu"], p["st_eps"]
        self.s = self.a = self.sg = 0.0

    def reset(self, p: Mapping[str, float]) -> None:
        self.st_w = 0.0
        self.st_a = p["st_a0"]

    def output(self, y: float, r: float, dr: float, ddr: float,
               x1: float, x2: float, x3: float) -> tuple[float, float, float]:
        e1 = y - r
        e2 = x2 - dr
        gamma = self.st_gamma
        s = e1 + spow(e2, gamma) / self.st_c
        sg = sgn(s)
        a = self.st_a
        v = -a * math.sqrt(abs(s)) * sg + self.st_w
        u = (ddr - (self.st_c / gamma) * spow(e2, 2.0 - gamma) + v) / self.g0
        self.s, self.a, self.sg = s, a, sg
        return u, s, a

    def advance(self, h: float, shortfall: float) -> None:
        a = self.a
        self.st_w -= h * self.st_eps * a * self.sg    # w' = -(b/2) sgn s, b = 2 eps a
        a += h * self.st_omega * sgn(abs(self.s) - self.st_mu)
        self.st_a = a if a > self.st_a_min else self.st_a_min


class LinearAdrc(ControlLaw):
    """Law 4: linear ADRC, Gao's bandwidth tuning (static: no state of its own)."""

    CONTINUOUS = True

    def __init__(self, p: Mapping[str, float]) -> None:
        super().__init__(p)
        self.wc = p["adrc_wc"]

    def output(self, y: float, r: float, dr: float, ddr: float,
               x1: float, x2: float, x3: float) -> tuple[float, float, float]:
        wc = self.wc
        u = (wc * wc * (r - x1) + 2.0 * wc * (dr - x2) + ddr - x3) / self.g0
        return u, 0.0, 0.0


class Pid(ControlLaw):
    """Law 5: PID on e = y - r with the observer's velocity, conditional-integration anti-windup."""

    STATE_KEYS = ("pid_int",)
    CONTINUOUS = True

    def __init__(self, p: Mapping[str, float]) -> None:
        super().__init__(p)
        self.pid_kp, self.pid_ki, self.pid_kd = p["pid_kp"], p["pid_ki"], p["pid_kd"]
        self.pid_u_limit = p["pid_u_limit"]
        self.u = self.e = 0.0

    def reset(self, p: Mapping[str, float]) -> None:
        self.pid_int = 0.0

    def output(self, y: float, r: float, dr: float, ddr: float,
               x1: float, x2: float, x3: float) -> tuple[float, float, float]:
        e = y - r
        u = -(self.pid_kp * e + self.pid_ki * self.pid_int + self.pid_kd * (x2 - dr))
        self.u, self.e = u, e
        return u, 0.0, 0.0

    def advance(self, h: float, shortfall: float) -> None:
        if abs(self.u) >= self.pid_u_limit and self.e * self.u < 0.0:
            return                                    # integrating would wind up further
        self.pid_int += h * self.e

    def rates(self, y: float, r: float, dr: float, ddr: float, u: float) -> tuple[float, ...]:
        if abs(self.u) >= self.pid_u_limit and self.e * self.u < 0.0:
            return (0.0,)
        return (self.e,)


class LawEntry:
    """One law of the registry: its number (the ``law`` parameter), names and class."""

    __slots__ = ("description", "law_class", "name", "number", "suffix")

    def __init__(self, number: int, name: str, suffix: str, description: str,
                 law_class: type[ControlLaw]) -> None:
        self.number = number
        self.name = name
        self.suffix = suffix          # of the archive names, e.g. example1-cf-atsmc.ssp
        self.description = description
        self.law_class = law_class


#: The laws, by number: the ``law`` parameter's enumeration and the build's archives derive
#: from this table.
LAWS: tuple[LawEntry, ...] = (
    LawEntry(1, "ATSMC", "atsmc", "adaptive integral terminal sliding mode control, eq. 17", Atsmc),
    LawEntry(2, "CF-ATSMC", "cf-atsmc", "chattering-free integral ATSMC, eq. 28",
             ChatteringFreeAtsmc),
    LawEntry(3, "ASTSMC", "astsmc",
             "adaptive super-twisting terminal SMC (ref. [1] of the paper, reconstructed)",
             SuperTwistingTsmc),
    LawEntry(4, "LADRC", "ladrc", "linear active disturbance rejection control", LinearAdrc),
    LawEntry(5, "PID", "pid", "proportional-integral-derivative control with anti-windup", Pid),
)

LAWS_BY_NUMBER: dict[int, LawEntry] = {entry.number: entry for entry in LAWS}

#: The numbers of the laws that offer the continuous reading (their CONTINUOUS).
CONTINUOUS_LAWS: tuple[int, ...] = tuple(e.number for e in LAWS if e.law_class.CONTINUOUS)
