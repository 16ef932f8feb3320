"""Step-size control of the adaptive macro step: error norms and the PI controller.

Pure arithmetic, no FMI (docs/cosimulation.md#adaptive-macro-step has the derivation):

- ``scaled_error``: the largest difference of two approximations of the exchanged values,
  each divided by ``atol + rtol * max(|a|, |b|)`` (the infinity norm; 1 means "at the
  tolerance").
- three error estimates of a macro step of length H:
  ``prediction`` (the default; no FMU call beyond the step's own): each input's prediction
  over the step (the polynomial of degree K, the coupling's extrapolation order, through
  its past exchanged values; K = 0: the held value) against the value its source delivers
  at the step's end, the local coupling error of the co-simulation literature (Kuebler and
  Schiehlen; Arnold, Clauss and Schierz; Busch), scaled by ``atol + rtol * |value|`` and
  weighted by (H / h0)^INTEGRATIONS (h0: the archive's own step): what the input's error leaves,
  integrated twice over the step, in a position driven through an acceleration (the hub
  torque and theta), in units of the tolerance at h0; err ~ H^(K + 1 + INTEGRATIONS);
  ``doubling``: one step of H against two steps of H/2 (Richardson); the zero-order-hold
  coupling is first order, so the difference estimates the error of the two half steps
  (divided by 2^p - 1 = 1);
  ``extrapolation``: the inputs held across the step (extrapolation of order 0) against
  their values at its end (what order 1, linear, would have approached); the mean
  difference over the step is half the jump.
- ``PIController``: h_new = h * clamp(safety * err^-(kI + kP) * err_prev^kP,
  min_factor, max_factor), the form of libcosim's ecco and of Gustafsson's PI control,
  with kI = 0.3 / k, kP = 0.4 / k for a local error of order k in h (Hairer and Wanner,
  Solving ODE II, IV.2: alpha = 0.7 / k, beta = 0.4 / k). After a rejection the step is cut
  by max(min_factor, safety * err^(-1/k)) and is not grown on the next step. Safety 0.9 and
  the limits 0.2 and 2 (Hairer and Wanner's values): a step that grows by 2 raises an error
  of order 3 by 8 at most, so one growth cannot overshoot the tolerance by more than the next
  rejection can undo, and a rejection, which costs a whole step of doSteps and a restore,
  stays rare; the cut to 0.2 at most keeps one noisy estimate from collapsing the step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: the error estimates and the order k of the local error each one measures (err ~ h^k), with
#: held inputs (the prediction's order grows with the extrapolation's: ``prediction_order``)
ESTIMATES = {"prediction": 3, "doubling": 2, "extrapolation": 1}


#: How many times a held input's error is integrated over the step on its way to the quantity
#: whose error matters: 2, a torque or force to a position through an acceleration (the
#: plant's theta). Measured (docs/cosimulation.md#work-precision): 1 (the input's integral)
#: spends 1.45 times the fixed step's doSteps at equal error on Example 1, law 2, 4 gives 1.1
#: there but less on pick-and-place; 2 is between on the sinusoid and the best on
#: pick-and-place.
INTEGRATIONS = 2


def prediction_order(extrapolation: int) -> int:
    """The order k of the prediction estimate (err ~ H^k) with extrapolation of order K:
    the input's error at the step's end is O(H^(K+1)), each integration adds one."""
    return extrapolation + 1 + INTEGRATIONS


def prediction_weight(step: float, base_step: float) -> float:
    """(H / h0)^INTEGRATIONS: the weight of a step's prediction error (see the module)."""
    return (step / base_step) ** INTEGRATIONS


def scaled_error(a: Sequence[float], b: Sequence[float], rtol: float, atol: float) -> float:
    """max_i |a_i - b_i| / (atol + rtol * max(|a_i|, |b_i|)); 0 for empty vectors."""
    worst = 0.0
    for x, y in zip(a, b):
        scale = atol + rtol * max(abs(x), abs(y))
        ratio = abs(x - y) / scale
        if ratio > worst or ratio != ratio:  # a NaN is the worst error
            worst = ratio if ratio == ratio else math.inf
    return worst


def doubling_error(one_step: Sequence[float], two_halves: Sequence[float], rtol: float,
                   atol: float, order: int = 1) -> float:
    """Richardson estimate of the error of the two half steps, scaled: the difference over
    2^order - 1 (order 1: the zero-order-hold coupling)."""
    return scaled_error(one_step, two_halves, rtol, atol) / (2.0 ** order - 1.0)


def extrapolation_error(held: Sequence[float], at_end: Sequence[float], rtol: float,
                        atol: float) -> float:
    """The mean difference over the step between the held inputs (order 0) and their linear
    interpolation to the values at the step's end (order 1): half the jump, scaled."""
    return 0.5 * scaled_error(held, at_end, rtol, atol)


@dataclass(frozen=True)
class PIController:
    """The PI step-size controller for a local error of order ``k`` (see the module)."""

    k: int
    safety: float = 0.9
    min_factor: float = 0.2
    max_factor: float = 2.0

    @property
    def k_i(self) -> float:
        return 0.3 / self.k

    @property
    def k_p(self) -> float:
        return 0.4 / self.k

    def accepted(self, h: float, err: float, err_prev: float | None, grow: bool = True) -> float:
        """The next step after an accepted step of ``h`` with scaled error ``err``
        (``err_prev``: that of the accepted step before, None at the first)."""
        if err <= 0.0:
            factor = self.max_factor
        else:
            factor = self.safety * err ** -(self.k_i + self.k_p)
            if err_prev is not None and err_prev > 0.0:
                factor *= err_prev ** self.k_p
        factor = min(max(factor, self.min_factor), self.max_factor)
        if not grow:
            factor = min(factor, 1.0)
        return h * factor

    def rejected(self, h: float, err: float) -> float:
        """The step to retry with after a step of ``h`` was rejected with ``err`` > 1."""
        factor = self.safety * err ** (-1.0 / self.k) if math.isfinite(err) else self.min_factor
        return h * min(max(factor, self.min_factor), 1.0)


def predicted(times: Sequence[float], values: Sequence[Sequence[float]], at: float) -> list[float]:
    """The value at ``at`` of the polynomial of degree len(times) - 1 through the points
    (times[j], values[j]), per component (Lagrange form; one point: its values, the hold)."""
    weights = []
    for j, t_j in enumerate(times):
        basis = 1.0
        for m, t_m in enumerate(times):
            if m != j:
                basis *= (at - t_m) / (t_j - t_m)
        weights.append(basis)
    result = []
    for i in range(len(values[0]) if values else 0):
        total = 0.0
        for w, row in zip(weights, values):
            total += w * row[i]
        result.append(total)
    return result


def prediction_error(prediction: Sequence[float], delivered: Sequence[float], rtol: float,
                     atol: float, weight: float = 1.0) -> float:
    """max_i weight |p_i - d_i| / (atol + rtol |d_i|): each input's prediction over the step
    against the value its source delivers at the step's end (``weight``: prediction_weight);
    a NaN is the worst error; 0 for no inputs."""
    worst = 0.0
    for p, d in zip(prediction, delivered):
        ratio = weight * abs(p - d) / (atol + rtol * abs(d))
        if ratio > worst or ratio != ratio:
            worst = ratio if ratio == ratio else math.inf
    return worst
