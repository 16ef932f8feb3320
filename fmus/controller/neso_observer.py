"""Nonlinear extended state observer (NESO) of the NESO-ATSMC controller (pure Python).

What it estimates
-----------------
The plant is of order n = 2 with the extended state of the paper's eq. (9)/(40)::

    x1' = x2,   x2' = x3 + g0 u,   x3' = Omega'       (x3 = Omega, the lumped disturbance)

Only y = x1 (the hub angle) is measured. With the estimation error e = y - x1_hat (the sign
of design/controller.md section 1: the paper's eq. (10) mixes two conventions and, as
printed, is unstable for a positive omega_3) the observer is the Guo-Zhao scaled form of the
paper's eq. (10) for n = 2::

    x1_hat' = x2_hat + delta * g1(e / delta^2)
    x2_hat' = x3_hat +         g2(e / delta^2) + g0 u_obs
    x3_hat' =     delta^-1 *   g3(e / delta^2)

In the scaled time tau = t / delta and scaled errors psi = (e / delta^2, e2 / delta, e3) the
error dynamics are psi1' = psi2 - g1(psi1), psi2' = psi3 - g2(psi1), psi3' = delta Omega' -
g3(psi1): delta is the time scale (the inverse bandwidth) of the observer, and the error
caused by a bounded Omega' shrinks with delta (Guo & Zhao 2011, the paper's ref. [58]).

The three choices of g_i (parameter ``kind``)
---------------------------------------------
1. ``LINEAR`` (default): g_i(r) = k_i r. For k = (3, 3, 1) the characteristic polynomial is
   (s + 1/delta)^3: Gao's linear ESO with all three poles at -1/delta.
2. ``FAL``: Han's fal, g_i(r) = k_i fal(r, a_i, eps), fal(r, a, eps) = |r|^a sgn r for
   |r| > eps and r / eps^(1 - a) inside. eps is in the scaled error r = e / delta^2, so the
   default eps = 1 with k = (3, 3, 1) makes the observer identical to the linear one near
   convergence (|e| < delta^2) and sub-linear (less peaking) for large errors.
3. ``GUO_ZHAO``: g1 = k1 r, g2 = k2 r + phi(r), g3 = k3 r with the bounded odd function
   phi(r) = A sin r for |r| <= pi/2 and A sgn r beyond (A = ``gz_amplitude``, 0.25 by default),
   the nonlinear example of Guo & Zhao: the slope of g2 stays in [k2, k2 + A], so the
   linearisation stays Hurwitz.

Not implemented: the paper's eq. (42) prints "cos 3(.)", "cos 5(.)", "cos 7(.)" as the
observer functions. cos is even and cos 0 = 1, so at zero estimation error the observer
would still be driven by constant terms (-delta, -0.2 and 0.4 / delta): the estimates carry a
constant bias and never converge, and an even function cannot give the sign-correcting action
the error dynamics need. The printed equation is garbled; it is not offered (controller.md).

Integration across a communication step (sampled data, zero-order hold)
-----------------------------------------------------------------------
The observer is a continuous-time system inside a sampled controller: across [t, t + h] the
measured y and the torque u_obs are held at their values at t (the zero-order hold of a
co-simulation master), and the observer ODE is integrated across the step:

- linear g with k = (3, 3, 1) (the default): the exact zero-order-hold solution. With y and u
  held the ODE is x' = A x + B [y, u] with A = [[-3w, 1, 0], [-3w^2, 0, 1], [-w^3, 0, 0]],
  w = 1/delta, whose equilibrium is x* = (y, 0, -g0 u). Then x(t + h) = x* + Phi (x(t) - x*),
  Phi = e^{A h}. A has the triple eigenvalue -w, so N = A + w I is nilpotent (N^3 = 0,
  Cayley-Hamilton) and Phi = e^{-w h} (I + h N + h^2/2 N^2), written out entry by entry in
  ``zoh_transition``. This is exact for every h (no substeps, no step-size limit, eigenvalues
  of Phi all e^{-h/delta} < 1, so unconditionally stable) and costs nine multiply-adds per
  step; Phi is cached for the last step size used.
- any other g (fal, Guo-Zhao, or linear with other gains): classical RK4 with equal substeps
  h_sub <= 2 delta / rho, rho = 2 max(c1, c2^(1/2), (c3/2)^(1/3)) the Fujiwara bound on the
  roots of the locally linearised scaled error polynomial s^3 + c1 s^2 + c2 s + c3 (c_i =
  the largest slope of g_i: k_i eps^(a_i - 1) for fal, k2 + A for Guo-Zhao's g2). Every local
  eigenvalue then satisfies |lambda h_sub| <= 2, inside RK4's stability region (2.78 on the
  negative real axis). For the default gains rho = 6 and h_sub <= delta / 3: one substep per
  1 ms at delta = 0.005..0.01, twelve at h = 20 ms and delta = 0.005. RK4's relative error
  per substep is then about (h_sub / delta)^5 / 120 < 3e-5 of the fast transient.

Limits: what is exact is the solution of the observer ODE for the held inputs. The held y is
a staircase of the true, moving y, so the estimates lag the true state by about h/2 plus the
observer's own lag 3 delta, and at h comparable with delta the estimates show the staircase's
ripple; this is a property of sampling, not of the integration, and it is what a step-size
study measures. The observer remains stable at any h (exact path) or at any h with the
substep bound (RK4 path).
"""

from __future__ import annotations

import math

LINEAR = 1
FAL = 2
GUO_ZHAO = 3

#: The observer kinds, by the integer of the ``observer`` parameter.
OBSERVER_KINDS = {LINEAR: "linear", FAL: "fal (Han)", GUO_ZHAO: "Guo-Zhao"}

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


class NesoObserver:
    """The extended state observer for n = 2: state (x1_hat, x2_hat, x3_hat = Omega_hat).

    ``g0``: nominal input gain; ``delta``: observer time scale [s] (poles at -1/delta for the
    default linear gains); ``kind``: LINEAR, FAL or GUO_ZHAO; ``gains``: (k1, k2, k3);
    ``fal_exponents``: (a1, a2, a3) and ``fal_eps`` for FAL; ``gz_amplitude``: the bound of
    phi for GUO_ZHAO.
    """

    __slots__ = (
        "_cache_h",
        "_inv_d",
        "_inv_d2",
        "_phi",
        "a1",
        "a2",
        "a3",
        "delta",
        "eps",
        "exact",
        "g0",
        "gz_amplitude",
        "k1",
        "k2",
        "k3",
        "kind",
        "max_substep",
        "x1",
        "x2",
        "x3",
    )

    def __init__(
        self,
        g0: float,
        delta: float,
        kind: int = LINEAR,
        gains: tuple[float, float, float] = (3.0, 3.0, 1.0),
        fal_exponents: tuple[float, float, float] = (1.0, 0.5, 0.25),
        fal_eps: float = 1.0,
        gz_amplitude: float = 0.25,
    ) -> None:
        if kind not in OBSERVER_KINDS:
            raise ValueError(f"observer kind {kind} is not one of {sorted(OBSERVER_KINDS)}")
        if not delta > 0.0:
            raise ValueError(f"observer delta = {delta} must be > 0")
        self.g0 = float(g0)
        self.delta = float(delta)
        self.kind = int(kind)
        self.k1, self.k2, self.k3 = (float(k) for k in gains)
        self.a1, self.a2, self.a3 = (float(a) for a in fal_exponents)
        self.eps = float(fal_eps)
        self.gz_amplitude = float(gz_amplitude)
        self._inv_d = 1.0 / self.delta
        self._inv_d2 = self._inv_d * self._inv_d
        self.exact = kind == LINEAR and (self.k1, self.k2, self.k3) == (3.0, 3.0, 1.0)
        # largest local slopes of g1..g3 (scaled), for the RK4 substep bound
        if kind == FAL:
            c1 = self.k1 * max(1.0, self.eps ** (self.a1 - 1.0))
            c2 = self.k2 * max(1.0, self.eps ** (self.a2 - 1.0))
            c3 = self.k3 * max(1.0, self.eps ** (self.a3 - 1.0))
        elif kind == GUO_ZHAO:
            c1, c2, c3 = self.k1, self.k2 + self.gz_amplitude, self.k3
        else:
            c1, c2, c3 = self.k1, self.k2, self.k3
        rho = 2.0 * max(c1, math.sqrt(c2), (0.5 * c3) ** (1.0 / 3.0))
        self.max_substep = 2.0 * self.delta / rho
        self.x1 = 0.0
        self.x2 = 0.0
        self.x3 = 0.0
        self._cache_h = -1.0
        self._phi = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    def reset(self, x1_hat: float, x2_hat: float, x3_hat: float) -> None:
        """Set the estimates (x1_hat, x2_hat, Omega_hat)."""
        self.x1 = float(x1_hat)
        self.x2 = float(x2_hat)
        self.x3 = float(x3_hat)

    def corrections(self, e: float) -> tuple[float, float, float]:
        """(delta g1, g2, g3 / delta) at the estimation error e = y - x1_hat."""
        r = e * self._inv_d2
        kind = self.kind
        if kind == LINEAR:
            return (self.delta * self.k1 * r, self.k2 * r, self.k3 * r * self._inv_d)
        if kind == FAL:
            eps = self.eps
            return (
                self.delta * self.k1 * fal(r, self.a1, eps),
                self.k2 * fal(r, self.a2, eps),
                self.k3 * fal(r, self.a3, eps) * self._inv_d,
            )
        return (
            self.delta * self.k1 * r,
            self.k2 * r + guo_zhao_phi(r, self.gz_amplitude),
            self.k3 * r * self._inv_d,
        )

    def derivatives(
        self, x1: float, x2: float, x3: float, y: float, u_obs: float
    ) -> tuple[float, float, float]:
        """Right-hand side of the observer ODE at estimates (x1, x2, x3) and inputs y, u_obs."""
        c1, c2, c3 = self.corrections(y - x1)
        return (x2 + c1, x3 + c2 + self.g0 * u_obs, c3)

    def advance(self, h: float, y: float, u_obs: float) -> None:
        """Advance the estimates across a step of length h with y and u_obs held."""
        if h <= 0.0:
            if h == 0.0:
                return
            raise ValueError(f"observer step h = {h} must be >= 0")
        if self.exact:
            self.advance_exact(h, y, u_obs)
        else:
            self.advance_rk4(h, y, u_obs, self.max_substep)

    def advance_exact(self, h: float, y: float, u_obs: float) -> None:
        """Exact zero-order-hold step of the linear ESO with k = (3, 3, 1): x* + Phi (x - x*)."""
        if h != self._cache_h:
            self._phi = zoh_transition(self._inv_d, h)
            self._cache_h = h
        p = self._phi
        z1 = self.x1 - y
        z2 = self.x2
        z3 = self.x3 + self.g0 * u_obs
        self.x1 = y + p[0] * z1 + p[1] * z2 + p[2] * z3
        self.x2 = p[3] * z1 + p[4] * z2 + p[5] * z3
        self.x3 = -self.g0 * u_obs + p[6] * z1 + p[7] * z2 + p[8] * z3

    def advance_rk4(self, h: float, y: float, u_obs: float, max_substep: float) -> None:
        """RK4 across h in ceil(h / max_substep) equal substeps, y and u_obs held."""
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
