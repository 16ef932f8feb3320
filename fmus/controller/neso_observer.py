"""Nonlinear extended state observer (NESO) of the NESO-ATSMC controller (pure Python).

Estimates (x1_hat, x2_hat, Omega_hat) of the n = 2 plant extended with the lumped disturbance
(the paper's eqs. 9-10, Guo-Zhao scaled form with time scale delta) from the measured hub
angle y and the torque u_obs. Three observer functions (linear, Han's fal, Guo-Zhao) and two
ways across a communication step: the current discrete ESO (sampled, default: predict across
the step, correct with y at the point) or the continuous ODE integrated with y held (exact for
the linear observer, RK4 otherwise). Equations, gains and accuracy: docs/controller.md,
section "Observer".
"""

from __future__ import annotations

import math

LINEAR = 1
FAL = 2
GUO_ZHAO = 3

#: The observer kinds, by the integer of the controller's ``observer`` parameter: (name,
#: description), the items of that parameter's enumeration.
OBSERVER_KINDS = {
    LINEAR: ("linear", "Gao's linear ESO, poles at -1/delta"),
    FAL: ("fal", "Han's fal functions"),
    GUO_ZHAO: ("guo-zhao", "Guo-Zhao's bounded sine correction"),
}

SAMPLED = 1
HOLD = 2

#: The ways across a communication step, by the integer of ``obs_discretization``: (name,
#: description), the items of that parameter's enumeration.
DISCRETIZATIONS = {
    SAMPLED: ("sampled", "current discrete ESO, poles e^(-h/delta)"),
    HOLD: ("hold", "continuous ODE integrated with y held"),
}

#: The linear gains (k1, k2, k3): triple pole at -1/delta.
GAINS = (3.0, 3.0, 1.0)

_HALF_PI = 0.5 * math.pi


def fal(r: float, a: float, eps: float) -> float:
    """Han's fal(r, a, eps): |r|^a sgn r for |r| > eps, r / eps^(1 - a) for |r| <= eps.

    The linear zone removes the infinite slope of |r|^a at 0 for a < 1; the two pieces meet
    continuously at |r| = eps.
    """
    if r > eps:
        return r**a
    if r < -eps:
        return -((-r) ** a)
    return r * eps ** (a - 1.0)


def guo_zhao_phi(r: float, amplitude: float) -> float:
    """phi(r) = amplitude sin r for |r| <= pi/2, amplitude sgn r beyond: bounded, odd, monotone."""
    if r > _HALF_PI:
        return amplitude
    if r < -_HALF_PI:
        return -amplitude
    return amplitude * math.sin(r)


def zoh_transition(omega: float, h: float) -> tuple[float, ...]:
    """Phi = e^{A h} of the linear ESO with the triple pole -omega, row by row (9 floats).

    A = [[-3w, 1, 0], [-3w^2, 0, 1], [-w^3, 0, 0]]; Phi = e^{-w h} (I + h N + h^2/2 N^2) with
    N = A + w I, N^2 = (1, 2w, w^2)' (w^2, -w, 1). With a = w h the entries are those below.
    """
    a = omega * h
    ex = math.exp(-a)
    a2 = a * a
    return (
        ex * (1.0 - 2.0 * a + 0.5 * a2),
        ex * h * (1.0 - 0.5 * a),
        ex * 0.5 * h * h,
        ex * omega * (a2 - 3.0 * a),
        ex * (1.0 + a - a2),
        ex * h * (1.0 + a),
        ex * omega * omega * (0.5 * a2 - a),
        -ex * omega * 0.5 * a2,
        ex * (1.0 + a + 0.5 * a2),
    )


def sampled_gains(delta: float, h: float) -> tuple[float, float, float]:
    """(l1, l2, l3) of the current discrete ESO with the triple pole beta = e^{-h/delta}."""
    if h <= 0.0:
        return (0.0, 0.0, 0.0)
    beta = math.exp(-h / delta)
    one = 1.0 - beta
    if one == 0.0:  # h so small that beta rounds to 1: the gains' limit, h (3/delta, ...) ~ 0
        return (0.0, 0.0, 0.0)
    return (1.0 - beta**3, 1.5 * one * one * (1.0 + beta) / h, one**3 / (h * h))


class NesoObserver:
    """The extended state observer for n = 2: estimates (x1_hat, x2_hat, x3_hat = Omega_hat).

    ``g0``: nominal input gain; ``delta``: observer time scale [s] (poles at -1/delta);
    ``kind``: LINEAR, FAL or GUO_ZHAO; ``fal_exponents`` (a1, a2, a3) and ``fal_eps`` for FAL;
    ``gz_amplitude``: the bound of phi for GUO_ZHAO; ``discretization``: SAMPLED or HOLD.

    State: ``x1, x2, x3`` and ``h_last``. For SAMPLED, (x1, x2, x3) is the prediction at the
    current communication point and ``estimates(y)`` corrects it with y; for HOLD it is the
    estimate itself and ``estimates(y)`` ignores y.
    """

    __slots__ = (
        "g0", "delta", "kind", "discretization", "a1", "a2", "a3", "eps", "gz_amplitude",
        "x1", "x2", "x3", "h_last", "exact", "max_substep", "_d2", "_inv_d", "_inv_d2",
        "_phi_h", "_phi", "_gain_h", "_gains",
    )

    def __init__(
        self,
        g0: float,
        delta: float,
        kind: int = LINEAR,
        fal_exponents: tuple[float, float, float] = (1.0, 0.5, 0.25),
        fal_eps: float = 1.0,
        gz_amplitude: float = 0.25,
        discretization: int = SAMPLED,
    ) -> None:
        if kind not in OBSERVER_KINDS:
            raise ValueError(f"observer kind {kind} is not one of {sorted(OBSERVER_KINDS)}")
        if discretization not in DISCRETIZATIONS:
            raise ValueError(f"discretization {discretization} is not one of "
                             f"{sorted(DISCRETIZATIONS)}")
        if not delta > 0.0:
            raise ValueError(f"observer delta = {delta} must be > 0")
        self.g0 = float(g0)
        self.delta = float(delta)
        self.kind = int(kind)
        self.discretization = int(discretization)
        self.a1, self.a2, self.a3 = (float(a) for a in fal_exponents)
        self.eps = float(fal_eps)
        self.gz_amplitude = float(gz_amplitude)
        self._d2 = self.delta * self.delta
        self._inv_d = 1.0 / self.delta
        self._inv_d2 = self._inv_d * self._inv_d
        self.exact = kind == LINEAR
        k1, k2, k3 = GAINS
        if kind == FAL:   # largest local slopes of g1..g3 in the scaled error
            c1 = k1 * max(1.0, self.eps ** (self.a1 - 1.0))
            c2 = k2 * max(1.0, self.eps ** (self.a2 - 1.0))
            c3 = k3 * max(1.0, self.eps ** (self.a3 - 1.0))
        elif kind == GUO_ZHAO:
            c1, c2, c3 = k1, k2 + self.gz_amplitude, k3
        else:
            c1, c2, c3 = k1, k2, k3
        rho = 2.0 * max(c1, math.sqrt(c2), (0.5 * c3) ** (1.0 / 3.0))
        self.max_substep = 2.0 * self.delta / rho
        self.x1 = self.x2 = self.x3 = 0.0
        self.h_last = 0.0
        self._phi_h = -1.0
        self._phi = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._gain_h = 0.0
        self._gains = (0.0, 0.0, 0.0)

    def reset(self, x1_hat: float, x2_hat: float, x3_hat: float, h_last: float = 0.0) -> None:
        """Set the state: (x1_hat, x2_hat, Omega_hat) and the length of the last step."""
        self.x1 = float(x1_hat)
        self.x2 = float(x2_hat)
        self.x3 = float(x3_hat)
        self.h_last = float(h_last)

    # -- the innovation shaping ---------------------------------------------------------------
    def corrections(self, e: float) -> tuple[float, float, float]:
        """Continuous observer: (delta g1, g2, g3 / delta) at the error e = y - x1_hat."""
        r = e * self._inv_d2
        kind = self.kind
        if kind == LINEAR:
            return (3.0 * self.delta * r, 3.0 * r, r * self._inv_d)
        if kind == FAL:
            eps = self.eps
            return (
                3.0 * self.delta * fal(r, self.a1, eps),
                3.0 * fal(r, self.a2, eps),
                fal(r, self.a3, eps) * self._inv_d,
            )
        return (3.0 * self.delta * r, 3.0 * r + guo_zhao_phi(r, self.gz_amplitude),
                r * self._inv_d)

    def shaped_innovation(self, e: float) -> tuple[float, float, float]:
        """Sampled observer: psi_i(e) = delta^2 g_i(e / delta^2) / k_i (= e when linear)."""
        kind = self.kind
        if kind == LINEAR:
            return (e, e, e)
        r = e * self._inv_d2
        d2 = self._d2
        if kind == FAL:
            eps = self.eps
            return (d2 * fal(r, self.a1, eps), d2 * fal(r, self.a2, eps),
                    d2 * fal(r, self.a3, eps))
        return (e, e + d2 * guo_zhao_phi(r, self.gz_amplitude) / 3.0, e)

    # -- estimates and steps ------------------------------------------------------------------
    def estimates(self, y: float) -> tuple[float, float, float]:
        """(x1_hat, x2_hat, Omega_hat) at the current communication point, y measured there.

        Pure: the state is not changed. SAMPLED corrects the prediction with y; HOLD returns
        the state.
        """
        if self.discretization == HOLD:
            return (self.x1, self.x2, self.x3)
        h = self.h_last
        if h != self._gain_h:
            self._gains = sampled_gains(self.delta, h)
            self._gain_h = h
        l1, l2, l3 = self._gains
        p1, p2, p3 = self.shaped_innovation(y - self.x1)
        return (self.x1 + l1 * p1, self.x2 + l2 * p2, self.x3 + l3 * p3)

    def advance(self, h: float, y: float, u_obs: float) -> None:
        """Advance across a communication step of length h; y (at its start) and u_obs held."""
        if h <= 0.0:
            if h == 0.0:
                return
            raise ValueError(f"observer step h = {h} must be >= 0")
        if self.discretization == HOLD:
            if self.exact:
                self.advance_exact(h, y, u_obs)
            else:
                self.advance_rk4(h, y, u_obs, self.max_substep)
        else:
            x1, x2, x3 = self.estimates(y)
            acc = x3 + self.g0 * u_obs
            self.x1 = x1 + h * (x2 + 0.5 * h * acc)
            self.x2 = x2 + h * acc
            self.x3 = x3
        self.h_last = h

    def derivatives(
        self, x1: float, x2: float, x3: float, y: float, u_obs: float
    ) -> tuple[float, float, float]:
        """Right-hand side of the continuous observer ODE at (x1, x2, x3), inputs y, u_obs."""
        c1, c2, c3 = self.corrections(y - x1)
        return (x2 + c1, x3 + c2 + self.g0 * u_obs, c3)

    def advance_exact(self, h: float, y: float, u_obs: float) -> None:
        """HOLD, linear: exact zero-order-hold step x* + Phi (x - x*), x* = (y, 0, -g0 u)."""
        if h != self._phi_h:
            self._phi = zoh_transition(self._inv_d, h)
            self._phi_h = h
        p = self._phi
        z1 = self.x1 - y
        z2 = self.x2
        z3 = self.x3 + self.g0 * u_obs
        self.x1 = y + p[0] * z1 + p[1] * z2 + p[2] * z3
        self.x2 = p[3] * z1 + p[4] * z2 + p[5] * z3
        self.x3 = -self.g0 * u_obs + p[6] * z1 + p[7] * z2 + p[8] * z3

    def advance_rk4(self, h: float, y: float, u_obs: float, max_substep: float) -> None:
        """HOLD: RK4 across h in ceil(h / max_substep) equal substeps, y and u_obs held."""
        n_sub = max(1, math.ceil(h / max_substep - 1e-9))
        hs = h / n_sub
        half = 0.5 * hs
        sixth = hs / 6.0
        f = self.derivatives
        x1, x2, x3 = self.x1, self.x2, self.x3
        for _ in range(n_sub):
            a1, a2, a3 = f(x1, x2, x3, y, u_obs)
            b1, b2, b3 = f(x1 + half * a1, x2 + half * a2, x3 + half * a3, y, u_obs)
            c1, c2, c3 = f(x1 + half * b1, x2 + half * b2, x3 + half * b3, y, u_obs)
            d1, d2, d3 = f(x1 + hs * c1, x2 + hs * c2, x3 + hs * c3, y, u_obs)
            x1 += sixth * (a1 + 2.0 * (b1 + c1) + d1)
            x2 += sixth * (a2 + 2.0 * (b2 + c2) + d2)
            x3 += sixth * (a3 + 2.0 * (b3 + c3) + d3)
        self.x1, self.x2, self.x3 = x1, x2, x3
