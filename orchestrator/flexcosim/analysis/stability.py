"""Predicted stability of the co-simulated loop: the linear map of one macro step (numpy only).

For a linear law (law 4, linear ADRC; law 5, PID) with the linear observer, and the plant
linearised at an operating point with its saturation inactive, one communication step of the
co-simulation is a linear map ``s_{k+1} = M(h) s_k`` of the loop's whole state: the plant's
state, the controller's (observer prediction, PID integral), and the values the master holds
between steps (the inputs of a Jacobi step, the history an input extrapolation needs). The
loop is stable at step ``h`` when the spectral radius of ``M(h)`` is below 1. The plant is
advanced exactly as its FMU integrates (RK4, ``ceil(h / max_internal_step)`` equal substeps,
the torque held), the controller exactly as its FMU computes (the sampled or held observer,
the law at the communication point). No FMI here: the caller builds the linear plant and
controller from the pure modules of fmus/ (flexcosim.studies.stability). Derivation,
assumptions and the comparison with measured limits: docs/cosimulation.md, "Predicted
stability".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

SCHEMES = ("jacobi", "gauss-seidel")


# -- the plant ---------------------------------------------------------------------------------
def jacobian(derivatives: Callable[[np.ndarray, float], np.ndarray], x_op: np.ndarray,
             tau_op: float, relative_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) = (df/dx, df/dtau) at (x_op, tau_op) by central differences of ``derivatives``.

    Central differences are exact for the plant's terms linear and quadratic in the state;
    the sin(theta) term's error is O(step^2) ~ 1e-12 relative.
    """
    x_op = np.asarray(x_op, dtype=float)
    n = len(x_op)
    columns = []
    for i in range(n):
        d = relative_step * max(1.0, abs(x_op[i]))
        up, down = x_op.copy(), x_op.copy()
        up[i] += d
        down[i] -= d
        columns.append((derivatives(up, tau_op) - derivatives(down, tau_op)) / (2.0 * d))
    d = relative_step * max(1.0, abs(tau_op))
    b = (derivatives(x_op, tau_op + d) - derivatives(x_op, tau_op - d)) / (2.0 * d)
    return np.column_stack(columns), b


@dataclass(frozen=True)
class LinearPlant:
    """x' = A x + b tau, theta = c x, integrated as the FMU does (RK4 substeps, tau held)."""

    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    max_internal_step: float

    def step_map(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, gamma): x(t + h) = Phi x(t) + gamma tau, for RK4 in the FMU's substeps.

        One RK4 substep of length s on x' = A x + b tau is x + s (I + sA/2 + (sA)^2/6 +
        (sA)^3/24)(A x + b tau): the stability polynomial R(sA) and its input column.
        """
        n_sub = max(1, math.ceil(h / self.max_internal_step - 1e-12))
        s = h / n_sub
        sa = s * self.A
        identity = np.eye(len(self.A))
        series = identity + sa / 2.0 + sa @ sa / 6.0 + sa @ sa @ sa / 24.0
        r = identity + series @ sa
        g = s * series @ self.b
        phi, gamma = identity, np.zeros(len(self.A))
        for _ in range(n_sub):
            phi, gamma = r @ phi, r @ gamma + g
        return phi, gamma

    def period_map(self, h: float, multiple: int) -> tuple[np.ndarray, np.ndarray]:
        """``multiple`` plant steps of ``h`` with one torque held across all of them."""
        phi, gamma = self.step_map(h)
        total_phi, total_gamma = np.eye(len(self.A)), np.zeros(len(self.A))
        for _ in range(multiple):
            total_phi, total_gamma = phi @ total_phi, phi @ total_gamma + gamma
        return total_phi, total_gamma


# -- the controller ----------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearController:
    """A linear law on the linear extended state observer, as the controller FMU computes it.

    Output at a communication point, the reference held at zero (a perturbation):
    ``u = k_y y + k_x . x_hat + k_i I``; the PID integral ``I' = y`` (``has_integral``).
    Observer across a controller step H: ``observer_maps(H)`` gives (E, l, F, g_y, g_u) with
    ``x_hat = E p + l y`` (the estimate from the prediction p and the measured y) and
    ``p_next = F x_hat + g_y y + g_u u_obs`` (docs/cosimulation.md, "Predicted stability").
    ``u_obs`` is u, or the measured torque when ``measured_torque``.
    """

    k_y: float
    k_x: np.ndarray
    k_i: float
    has_integral: bool
    observer_maps: Callable[[float], tuple[np.ndarray, ...]]
    measured_torque: bool = False

    @property
    def size(self) -> int:
        return 3 + (1 if self.has_integral else 0)


def sampled_observer_maps(g0: float, gains: tuple[float, float, float],
                          h: float) -> tuple[np.ndarray, ...]:
    """The current discrete ESO (fmus/controller/neso_observer.py, SAMPLED): correct with
    gains (l1, l2, l3) at the point, then predict x1 + h (x2 + h/2 (x3 + g0 u)), x2 + h (x3 +
    g0 u), x3."""
    gain = np.asarray(gains, dtype=float)
    e = np.eye(3) - np.outer(gain, [1.0, 0.0, 0.0])
    f = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    g_u = g0 * np.array([0.5 * h * h, h, 0.0])
    return e, gain, f, np.zeros(3), g_u


def held_observer_maps(g0: float, transition: np.ndarray) -> tuple[np.ndarray, ...]:
    """The linear ESO integrated exactly with y and u held (HOLD): p_next = x* + Phi (p - x*),
    x* = (y, 0, -g0 u); the estimate is the state itself."""
    phi = np.asarray(transition, dtype=float).reshape(3, 3)
    rest = np.eye(3) - phi
    return np.eye(3), np.zeros(3), phi, rest[:, 0], -g0 * rest[:, 2]


# -- input extrapolation -------------------------------------------------------------------------
def extrapolation_weights(order: int, at: float) -> np.ndarray:
    """Weights c_j of the degree-``order`` polynomial through the values at -j steps (j = 0..order),
    evaluated ``at`` steps after the newest: c_0 = 1 for order 0 (the zero-order hold)."""
    if order < 0:
        raise ValueError(f"extrapolation order {order} must be >= 0")
    nodes = [-float(j) for j in range(order + 1)]
    weights = []
    for j, node in enumerate(nodes):
        w = 1.0
        for i, other in enumerate(nodes):
            if i != j:
                w *= (at - other) / (node - other)
        weights.append(w)
    return np.array(weights)


# -- the coupled step ------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Layout:
    """Where each part of the loop's state sits in the vector s."""

    n_plant: int
    n_controller: int
    n_history: int     # torque values kept for extrapolation (Jacobi: the held ones too)
    jacobi: bool

    @property
    def plant(self) -> slice:
        return slice(0, self.n_plant)

    @property
    def controller(self) -> slice:
        return slice(self.n_plant, self.n_plant + self.n_controller)

    @property
    def history(self) -> slice:
        start = self.n_plant + self.n_controller
        return slice(start, start + self.n_history)

    @property
    def held_y(self) -> int:          # Jacobi: the controller's held y
        return self.n_plant + self.n_controller + self.n_history

    @property
    def held_measured(self) -> int:   # Jacobi: the controller's held tau_applied
        return self.held_y + 1

    @property
    def size(self) -> int:
        return self.n_plant + self.n_controller + self.n_history + (2 if self.jacobi else 0)


def _controller_rows(ctrl: LinearController, h: float, y: np.ndarray, z: np.ndarray,
                     measured: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, z_next) as rows over s: the law's output and the controller's step, given the rows
    of its y input, its state and its measured-torque input."""
    e, gain, f, g_y, g_u = ctrl.observer_maps(h)
    p = z[:3]
    x_hat = e @ p + np.outer(gain, y)
    u = ctrl.k_y * y + ctrl.k_x @ x_hat
    if ctrl.has_integral:
        u = u + ctrl.k_i * z[3]
    u_obs = measured if ctrl.measured_torque else u
    z_next = np.zeros((ctrl.size, size))
    z_next[:3] = f @ x_hat + np.outer(g_y, y) + np.outer(g_u, u_obs)
    if ctrl.has_integral:
        z_next[3] = z[3] + h * y
    return u, z_next


def step_map(plant: LinearPlant, ctrl: LinearController, h: float, scheme: str,
             multiple: int = 1, extrapolation: int = 0, at: float = 0.5) -> np.ndarray:
    """M such that s_{k+1} = M s_k over one controller period (``multiple`` macro steps of h).

    ``scheme``: "gauss-seidel" (the controller reads y at the point, the plant gets that u) or
    "jacobi" (every component steps from the inputs of the previous exchange; the plant gets
    the u computed from the previous y). The torque the plant holds across the period is the
    degree-``extrapolation`` polynomial through the torque values of the last exchanges,
    evaluated ``at`` periods after the newest (order 0: the zero-order hold, the master's
    default).
    """
    if scheme not in SCHEMES:
        raise ValueError(f"scheme {scheme!r}: choose {' or '.join(SCHEMES)}")
    if multiple < 1:
        raise ValueError(f"controller step multiple {multiple} must be >= 1")
    jacobi = scheme == "jacobi"
    layout = _Layout(len(plant.A), ctrl.size, extrapolation + (1 if jacobi else 0), jacobi)
    size = layout.size
    rows = np.eye(size)
    x, z, history = rows[layout.plant], rows[layout.controller], rows[layout.history]
    period = multiple * h
    phi, gamma = plant.period_map(h, multiple)
    weights = extrapolation_weights(extrapolation, at)
    m = np.zeros((size, size))
    if jacobi:
        y_held, measured_held = rows[layout.held_y], rows[layout.held_measured]
        tau = weights @ history                      # history[0]: the torque exchanged last
        _, z_next = _controller_rows(ctrl, period, y_held, z, measured_held, size)
        x_next = phi @ x + np.outer(gamma, tau)
        # the exchange at the end: u of the new controller state with the y it still holds
        u_read, _ = _controller_rows(ctrl, period, y_held, z_next, measured_held, size)
        m[layout.held_y] = plant.c @ x_next
        m[layout.held_measured] = tau
        new_history = np.vstack([u_read[None, :], history[:-1]])
    else:
        y = plant.c @ x
        u, _ = _controller_rows(ctrl, period, y, z, np.zeros(size), size)
        known = np.vstack([u[None, :], history])    # u now, then the previous torques
        tau = weights @ known
        _, z_next = _controller_rows(ctrl, period, y, z, tau, size)
        x_next = phi @ x + np.outer(gamma, tau)
        new_history = known[:-1]
    m[layout.plant] = x_next
    m[layout.controller] = z_next
    m[layout.history] = new_history
    return m


def spectral_radius(matrix: np.ndarray) -> float:
    """max |eigenvalue|."""
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def largest_stable_step(radius: Callable[[float], float], steps: list[float],
                        relative_tolerance: float = 1e-4) -> float | None:
    """The step where ``radius`` first reaches 1 along the increasing ``steps``, refined by
    bisection on rho = 1 between the last stable and the first unstable step; None when every
    step is stable. ``steps[0]`` must be stable (else ValueError)."""
    steps = sorted(steps)
    if radius(steps[0]) >= 1.0:
        raise ValueError(f"the loop is already unstable at the smallest step {steps[0]:g} s")
    low = steps[0]
    for high in steps[1:]:
        if radius(high) >= 1.0:
            while high - low > relative_tolerance * low:
                middle = 0.5 * (low + high)
                if radius(middle) < 1.0:
                    low = middle
                else:
                    high = middle
            return low
        low = high
    return None
