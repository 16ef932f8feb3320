"""An independent reference of the flexible-link plant, written with numpy from plant.md.

It shares no code with fmus/plant/flexlink_dynamics.py: the mass matrix of the full
(1 + N) x (1 + N) Lagrange system is assembled as a dense numpy matrix and solved with
numpy.linalg.solve, and the mode shapes' tip values come from evaluating phi_i(L) directly.
scipy's solve_ivp integrates it at tight tolerance over each communication interval with the
input held, the same zero-order hold a co-simulation master applies.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

ROOTS = np.array([1.8751040687, 4.6940911330, 7.8547574382])


class ReferencePlant:
    """Dense-matrix form of plant.md's equations of motion."""

    def __init__(self, J_hub=0.1, L=1.0, rho=0.2, EI=1.0, m_tip=0.0, n_modes=2, zeta=0.01,
                 b_hub=0.0, tau_min=-10.5, tau_max=10.0, d_cos=0.1, d_sin=0.3, d_omega=1.0,
                 theta0=1.0, dtheta0=1.0):
        n = n_modes
        b = ROOTS[:n]
        s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        phi_tip = np.cosh(b) - np.cos(b) - s * (np.sinh(b) - np.sin(b))  # phi_i(L)
        # integrals by quadrature, not by the closed forms
        xg, wg = np.polynomial.legendre.leggauss(60)
        xs = 0.5 * L * (xg + 1.0)
        ws = 0.5 * L * wg
        phi = (np.cosh(np.outer(b, xs) / L) - np.cos(np.outer(b, xs) / L)
               - s[:, None] * (np.sinh(np.outer(b, xs) / L) - np.sin(np.outer(b, xs) / L)))
        self.n = n
        self.J_t = J_hub + rho * L**3 / 3 + m_tip * L**2
        self.h = rho * (phi * xs) @ ws + m_tip * L * phi_tip
        self.M = rho * (phi * ws) @ phi.T + m_tip * np.outer(phi_tip, phi_tip)
        w = (b / L) ** 2 * np.sqrt(EI / rho)
        self.K = np.diag(w**2 * rho * L)
        self.D = np.diag(2 * zeta * w * rho * L)
        self.phi_tip = phi_tip
        self.b_hub = b_hub
        self.tau_min, self.tau_max = tau_min, tau_max
        self.d_cos, self.d_sin, self.d_omega = d_cos, d_sin, d_omega
        self.x0 = np.concatenate(([theta0, dtheta0], np.zeros(2 * n)))
        self.g0 = 1.0 / (self.J_t - self.h @ np.linalg.solve(self.M, self.h))

    def full_mass(self, delta):
        n = self.n
        A = np.empty((n + 1, n + 1))
        A[0, 0] = self.J_t + delta @ self.M @ delta
        A[0, 1:] = self.h
        A[1:, 0] = self.h
        A[1:, 1:] = self.M
        return A

    def reduced_inertia(self, delta):
        return self.J_t + delta @ self.M @ delta - self.h @ np.linalg.solve(self.M, self.h)

    def rhs(self, t, x, tau, tau_ext=0.0):
        n = self.n
        theta, w = x[0], x[1]
        delta, ddelta = x[2:2 + n], x[2 + n:]
        tau_sat = min(max(tau, self.tau_min), self.tau_max)
        dist = self.d_cos * np.cos(self.d_omega * t) + self.d_sin * np.sin(theta)
        tau_total = tau_sat + tau_ext + self.reduced_inertia(delta) * dist
        f = np.empty(n + 1)
        f[0] = tau_total - 2 * w * (delta @ self.M @ ddelta) - self.b_hub * w
        f[1:] = w * w * (self.M @ delta) - self.D @ ddelta - self.K @ delta
        acc = np.linalg.solve(self.full_mass(delta), f)
        return np.concatenate(([w, acc[0]], ddelta, acc[1:]))

    def energy(self, x):
        n = self.n
        w = x[1]
        delta, ddelta = x[2:2 + n], x[2 + n:]
        q_dot = np.concatenate(([w], ddelta))
        return 0.5 * q_dot @ self.full_mass(delta) @ q_dot + 0.5 * delta @ self.K @ delta

    def simulate_zoh(self, torque, step, n_steps, rtol=1e-12, atol=1e-13):
        """States at t = k step, k = 0..n_steps, with torque(t_k) held over each interval."""
        xs = np.empty((n_steps + 1, self.x0.size))
        xs[0] = self.x0
        x = self.x0
        for k in range(n_steps):
            t0 = k * step
            u = torque(t0)
            sol = solve_ivp(self.rhs, (t0, t0 + step), x, method="DOP853", args=(u,),
                            rtol=rtol, atol=atol)
            x = sol.y[:, -1]
            xs[k + 1] = x
        return xs
