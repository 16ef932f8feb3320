"""Verification-grade orders of convergence in the macro step (pure numpy, no FMI).

The practice of Roache's grid convergence index and ASME V&V 20, applied to the
communication step h of a co-simulation (docs/cosimulation.md#verification-grade-orders):

- ``local_orders``: the observed order between each pair of consecutive steps,
  p_i = ln(e_{i+1} / e_i) / ln(h_{i+1} / h_i);
- ``asymptotic_range``: from the smallest step up, the longest run of consecutive local
  orders (at least two: three steps) that hold an order: all positive, no drift or scatter
  beyond the tolerance (their spread, max - min, at most ORDER_TOLERANCE times the expected
  order, or their mean where theory gives none) and, where theory gives an order
  (``expected_order``: the scheme, the reading, the extrapolation order K), each within the
  tolerance of it. The leading term C h^p dominates as h -> 0, so the range starts at the
  smallest step: local orders that agree only at larger steps (a fit across the
  pre-asymptotic range, near a stability limit) while the smallest disagree are not an
  order, and neither are steps whose smallest reach the reference's or round-off's floor
  (a finer reference, or the reference-free estimate below, tells which);
- ``trend``: what the local orders do as the step grows: "rising" or "falling" (monotone, by
  more than the tolerance), "scattered" (neither, beyond it) or "steady" (within it); a
  series is "asymptotic" (its ``label``) only with a range, else "pre-asymptotic" with the
  trend of its local orders named;
- ``analyse``: the fitted order over that range only, its uncertainty (the largest deviation
  of a local order in the range from it), the fit over every step for comparison, and the
  GCI of every pair: Roache's safety factor 1.25 in the asymptotic range (with the range's
  order), 3 outside it (with the expected order, else the fit over every step), as Roache
  and ASME V&V 20 ask of a study that has not shown its order;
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
from itertools import pairwise

import numpy as np

#: the stated tolerance of an order, relative: the spread of the local orders in a range, and
#: each one's distance to the expected order, at most this fraction of the expected order (of
#: their mean where theory gives none)
ORDER_TOLERANCE = 0.1
#: the fewest steps an asymptotic range has (two local orders to agree)
MIN_RANGE_STEPS = 3
#: Roache's safety factors of the GCI: in the asymptotic range, and outside it
SAFETY_FACTOR_VERIFIED = 1.25
SAFETY_FACTOR_UNVERIFIED = 3.0
#: the labels of a series
ASYMPTOTIC, PRE_ASYMPTOTIC = "asymptotic", "pre-asymptotic"


def expected_order(extrapolation: int, sampled: bool, input_derivatives: bool = False) -> float:
    """The order theory gives a co-simulation of the macro step h (docs/cosimulation.md#input-
    extrapolation): 1 for a sampled (digital) controller, whose hold is part of it; else 1
    for held inputs, 2 with input derivatives or an extrapolation of degree K >= 1 (its
    mean is held: a constant over the step leaves an O(h^3) local error in any state that
    integrates the input twice, so K = 2 stays at 2)."""
    if sampled:
        return 1.0
    if input_derivatives:
        return 2.0
    return float(min(extrapolation + 1, 2))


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


def _scale(orders: Sequence[float], expected: float | None) -> float:
    """What the tolerance is a fraction of: the expected order, else the local orders' mean."""
    return expected if expected is not None else sum(orders) / len(orders)


def _steady(orders: Sequence[float], tolerance: float, expected: float | None) -> bool:
    """No drift or scatter beyond the tolerance: spread <= tolerance times the scale."""
    return max(orders) - min(orders) <= tolerance * abs(_scale(orders, expected))


def _agree(orders: Sequence[float], tolerance: float, expected: float | None) -> bool:
    """The local orders hold an order: positive, steady, and each near the expected one."""
    if not all(p > 0.0 for p in orders) or not _steady(orders, tolerance, expected):
        return False
    return expected is None or all(abs(p - expected) <= tolerance * expected for p in orders)


def trend(orders: Sequence[float], tolerance: float = ORDER_TOLERANCE,
          expected: float | None = None) -> str | None:
    """What the local orders (ascending steps) do as the step grows: "steady" where they hold
    an order (``_agree``), else "rising" or "falling" (monotone), "steady" (they agree with
    each other within the tolerance, away from the expected order) or "scattered"; None with
    fewer than two."""
    if len(orders) < 2:
        return None
    if _agree(orders, tolerance, expected):
        return "steady"
    differences = [b - a for a, b in pairwise(orders)]
    if all(d > 0.0 for d in differences):
        return "rising"
    if all(d < 0.0 for d in differences):
        return "falling"
    return "steady" if _steady(orders, tolerance, expected) else "scattered"


def asymptotic_range(orders: Sequence[float], tolerance: float = ORDER_TOLERANCE,
                     expected: float | None = None) -> tuple[int, int] | None:
    """(0, last): indices of the first and last step of the asymptotic range (module doc),
    which starts at the smallest step, or None."""
    for length in range(len(orders), MIN_RANGE_STEPS - 2, -1):
        if _agree(orders[:length], tolerance, expected):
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
    safety_factor: float                     # of the range's GCI, else of every pair's
    expected_order: float | None = None      # what theory gives, if it gives one
    label: str = PRE_ASYMPTOTIC              # ASYMPTOTIC or PRE_ASYMPTOTIC
    trend: str | None = None                 # of the range's local orders, else of them all
    tolerance: float = ORDER_TOLERANCE
    gci: list[dict[str, float]] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def gci_rows(steps: Sequence[float], errors: Sequence[float], order: float,
             factor: float) -> list[dict[str, float]]:
    """Roache's GCI of each pair of consecutive steps, on the finer one:
    factor |e_coarse - e_fine| / (r^order - 1); none without a positive order."""
    if not (math.isfinite(order) and order > 0.0):
        return []
    rows = []
    for i in range(len(steps) - 1):
        ratio = steps[i + 1] / steps[i]
        rows.append({"step": steps[i], "coarse_step": steps[i + 1], "safety_factor": factor,
                     "order": order,
                     "gci": factor * abs(errors[i + 1] - errors[i]) / (ratio ** order - 1.0)})
    return rows


def analyse(steps: Sequence[float], errors: Sequence[float | None],
            tolerance: float = ORDER_TOLERANCE, expected: float | None = None) -> OrderAnalysis:
    """Local orders, asymptotic range, fitted order, label and GCI of errors against steps.

    ``errors`` are measured (against a reference run) or estimated (against Richardson's
    f_0); non-finite or non-positive ones are left out. ``expected``: the order theory gives
    (``expected_order``), None where it gives none. The GCI of each pair is
    Fs |e_coarse - e_fine| / (r^p - 1) on the finer step, Roache's band on its error: in the
    range Fs = 1.25 with its fitted p, outside it Fs = 3 with the expected p (else the fit
    over every step).
    """
    h, e = _usable(steps, errors)
    p_local = local_orders(h, e)
    found = asymptotic_range(p_local, tolerance, expected)
    order_all = fit(h, e)
    outside = expected if expected is not None else order_all
    if found is None:
        return OrderAnalysis(h, e, p_local, None, False, order_all, math.nan, order_all,
                             SAFETY_FACTOR_UNVERIFIED, expected, PRE_ASYMPTOTIC,
                             trend(p_local, tolerance, expected), tolerance,
                             gci_rows(h, e, outside, SAFETY_FACTOR_UNVERIFIED))
    first, last = found
    order = fit(h[first:last + 1], e[first:last + 1])
    spread = max(abs(p - order) for p in p_local[first:last])
    gci = (gci_rows(h[first:last + 1], e[first:last + 1], order, SAFETY_FACTOR_VERIFIED)
           + gci_rows(h[last:], e[last:], outside, SAFETY_FACTOR_UNVERIFIED))
    return OrderAnalysis(h, e, p_local, [h[first], h[last]], True, order, spread, order_all,
                         SAFETY_FACTOR_VERIFIED, expected, ASYMPTOTIC,
                         trend(p_local[first:last], tolerance, expected), tolerance, gci)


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
