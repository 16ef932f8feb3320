"""Verification-grade orders of convergence in the macro step (pure numpy, no FMI).

The practice of Roache's grid convergence index and ASME V&V 20, applied to the
communication step h of a co-simulation (docs/cosimulation.md#verification-grade-orders):

- ``local_orders``: the observed order between each pair of consecutive steps,
  p_i = ln(e_{i+1} / e_i) / ln(h_{i+1} / h_i);
- ``asymptotic_range``: from the smallest step up, the longest run of consecutive local
  orders that agree (all positive, each within ORDER_TOLERANCE of their mean, relative), with
  at least two local orders (three steps). The leading term C h^p dominates as h -> 0, so the
  range starts at the smallest step: local orders that agree only at larger steps (a fit
  across the pre-asymptotic range, near a stability limit) while the smallest disagree are
  not an order, and neither are steps whose smallest reach the reference's or round-off's
  floor (a finer reference, or the reference-free estimate below, tells which);
- ``analyse``: the fitted order over that range only, its uncertainty (the largest deviation
  of a local order in the range from it), the fit over every step for comparison, and the
  GCI of each pair in the range with the safety factor 1.25 (three or more steps in range)
  or 3 (fewer);
- ``difference_order`` and ``richardson``: the reference-free side. From the solutions
  themselves (no reference run), the norms of differences between consecutive solutions
  d_i = ||f(h_{i+1}) - f(h_i)|| = C h_i^p (r_i^p - 1) give the order, and Richardson's
  extrapolation f_0 = f_1 + (f_1 - f_2) / (r^p - 1) from the two smallest steps estimates the
  step-zero solution and so each run's error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

#: local orders agree when each lies within this fraction of their mean
ORDER_TOLERANCE = 0.1
#: the fewest steps an asymptotic range has (two local orders to agree)
MIN_RANGE_STEPS = 3
#: Roache's safety factors of the GCI: with three or more steps in the range, and otherwise
SAFETY_FACTOR_VERIFIED = 1.25
SAFETY_FACTOR_UNVERIFIED = 3.0


def _usable(steps: Sequence[float], errors: Sequence[float | None]) -> tuple[list[float], list[float]]:
    """Steps (ascending, distinct) with a finite positive error."""
    pairs = sorted((float(h), float(e)) for h, e in zip(steps, errors)
                   if e is not None and math.isfinite(e) and e > 0.0 and h > 0.0)
    kept: list[tuple[float, float]] = []
    for h, e in pairs:
        if not kept or h > kept[-1][0] * (1.0 + 1e-12):
            kept.append((h, e))
    return [h for h, _ in kept], [e for _, e in kept]


def local_orders(steps: Sequence[float], errors: Sequence[float]) -> list[float]:
    """p_i between steps[i] and steps[i + 1] (ascending steps, positive errors)."""
    return [math.log(errors[i + 1] / errors[i]) / math.log(steps[i + 1] / steps[i])
            for i in range(len(steps) - 1)]


def _agree(orders: Sequence[float], tolerance: float) -> bool:
    mean = sum(orders) / len(orders)
    return mean > 0.0 and all(p > 0.0 and abs(p - mean) <= tolerance * mean for p in orders)


def asymptotic_range(orders: Sequence[float], tolerance: float = ORDER_TOLERANCE) -> tuple[int, int] | None:
    """(0, last): indices of the first and last step of the asymptotic range (module doc),
    which starts at the smallest step, or None."""
    for length in range(len(orders), MIN_RANGE_STEPS - 2, -1):
        if _agree(orders[:length], tolerance):
            return 0, length
    return None


def fit(steps: Sequence[float], errors: Sequence[float]) -> float:
    """Least-squares slope of ln(error) against ln(step); nan with fewer than two points."""
    if len(steps) < 2:
        return math.nan
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


@dataclass
class OrderAnalysis:
    """The verification of one series of runs (see the module doc); JSON-ready via as_dict."""

    steps: list[float]
    errors: list[float]
    local_orders: list[float]
    asymptotic_range: list[float] | None     # [h_min, h_max] or None
    asymptotic: bool
    order: float                             # over the range, else over every step
    order_uncertainty: float                 # largest |local order - order| in the range
    order_all_steps: float                   # the fit over every step (not a verified order)
    safety_factor: float
    gci: list[dict[str, float]] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def analyse(steps: Sequence[float], errors: Sequence[float | None],
            tolerance: float = ORDER_TOLERANCE) -> OrderAnalysis:
    """Local orders, asymptotic range, fitted order and GCI of errors against steps.

    ``errors`` are measured (against a reference run) or estimated (against Richardson's
    f_0); non-finite or non-positive ones are left out. The GCI of each pair of the range is
    Fs |e_coarse - e_fine| / (r^p - 1) on the finer step: Roache's band on its error.
    """
    h, e = _usable(steps, errors)
    p_local = local_orders(h, e)
    found = asymptotic_range(p_local, tolerance)
    order_all = fit(h, e)
    if found is None:
        return OrderAnalysis(h, e, p_local, None, False, order_all, math.nan, order_all,
                             SAFETY_FACTOR_UNVERIFIED)
    first, last = found
    order = fit(h[first:last + 1], e[first:last + 1])
    spread = max(abs(p - order) for p in p_local[first:last])
    in_range = last - first + 1
    factor = SAFETY_FACTOR_VERIFIED if in_range >= MIN_RANGE_STEPS else SAFETY_FACTOR_UNVERIFIED
    gci = []
    for i in range(first, last):
        ratio = h[i + 1] / h[i]
        gci.append({"step": h[i], "coarse_step": h[i + 1],
                    "gci": factor * abs(e[i + 1] - e[i]) / (ratio ** order - 1.0)})
    return OrderAnalysis(h, e, p_local, [h[first], h[last]], True, order, spread, order_all,
                         factor, gci)


def difference_order(steps: Sequence[float], differences: Sequence[float],
                     iterations: int = 50) -> float:
    """The order p of d_i = C h_i^p (r_i^p - 1), r_i = h_{i+1} / h_i, fitted by least squares
    (fixed-point iteration on the factor r_i^p - 1, exact after one pass on a geometric grid).

    ``steps`` ascending; ``differences[i]`` = ||f(steps[i + 1]) - f(steps[i])|| (one fewer).
    """
    pairs = [(steps[i], steps[i + 1] / steps[i], d) for i, d in enumerate(differences)
             if math.isfinite(d) and d > 0.0]
    if len(pairs) < 2:
        return math.nan
    h = [x for x, _, _ in pairs]
    r = np.array([ratio for _, ratio, _ in pairs])
    d = [x for _, _, x in pairs]
    p = fit(h, d)
    for _ in range(iterations):
        if not p > 0.0:
            return p
        corrected = np.array(d) / (r ** p - 1.0)
        new = fit(h, list(corrected))
        if abs(new - p) < 1e-12:
            return new
        p = new
    return p


def richardson(finest: np.ndarray, second: np.ndarray, ratio: float, order: float) -> np.ndarray:
    """Richardson's step-zero estimate f_0 = f_1 + (f_1 - f_2) / (r^p - 1) from the solutions
    at the two smallest steps (f_1 at h, f_2 at r h)."""
    return finest + (finest - second) / (ratio ** order - 1.0)
