"""The verification of a step-size study's series: orders, asymptotic range, Richardson, GCI.

For one series of runs (an algorithm with its extrapolation order and controller step) and
one error signal and measure, ``verify`` puts together the maths of flexcosim.analysis.orders: the
analysis of the errors against the reference run (local orders, asymptotic range, the order
fitted over it, its uncertainty, the expected order, the label and trend, the GCI), and the
reference-free side from the runs' solutions themselves (the order of the differences
between consecutive solutions over the same steps, Richardson's step-zero estimate from the
two smallest, and each run's error against it). docs/cosimulation.md#verification-grade-orders
says what each means.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from flexcosim.analysis import orders as verification

#: the measures of a difference of two solutions on the common grid
NORMS = {"rms": lambda d: float(np.sqrt(np.mean(d ** 2))), "max": lambda d: float(np.max(np.abs(d)))}


def _range_steps(steps: list[float], analysis: verification.OrderAnalysis) -> list[float]:
    """The steps of the asymptotic range, else every step."""
    if analysis.asymptotic_range is None:
        return steps
    low, high = analysis.asymptotic_range
    return [h for h in steps if low * (1 - 1e-12) <= h <= high * (1 + 1e-12)]


def reference_free(steps: list[float], solutions: list[np.ndarray], norm) -> dict[str, Any]:
    """Order of the differences of consecutive solutions (ascending ``steps``) over them all,
    and Roache's three-step estimate: the order of the three smallest, Richardson's f_0 from
    the two smallest with it, and each solution's distance to f_0 (its estimated error)."""
    out: dict[str, Any] = {"richardson_order": math.nan, "richardson_fine_order": math.nan,
                           "richardson_errors": [math.nan] * len(steps)}
    if len(steps) < 3:
        return out
    differences = [norm(solutions[i + 1] - solutions[i]) for i in range(len(steps) - 1)]
    out["richardson_order"] = verification.difference_order(steps, differences)
    order = verification.difference_order(steps[:3], differences[:2])
    out["richardson_fine_order"] = order
    if not (math.isfinite(order) and order > 0.0):
        return out
    f0 = verification.richardson(solutions[0], solutions[1], steps[1] / steps[0], order)
    out["richardson_errors"] = [norm(f - f0) for f in solutions]
    return out


def verify(steps: list[float], errors: list[float | None],
           solutions: dict[float, np.ndarray], measure: str,
           expected: float | None = None) -> dict[str, Any]:
    """The verification fields of one (series, signal, measure): flexcosim.analysis.orders.analyse
    of ``errors`` against ``steps`` (``expected``: the order theory gives the series, None
    where it gives none), plus the reference-free fields over the steps of the asymptotic
    range that have a solution (``solutions``: per step, on the common grid)."""
    analysis = verification.analyse(steps, errors, expected=expected)
    chosen = [h for h in _range_steps(analysis.steps, analysis) if h in solutions]
    free = reference_free(chosen, [solutions[h] for h in chosen], NORMS[measure])
    estimated = dict(zip(chosen, free["richardson_errors"]))
    return {**analysis.as_dict(), "richardson_order": free["richardson_order"],
            "richardson_fine_order": free["richardson_fine_order"],
            "richardson_steps": chosen,
            "richardson_errors": [estimated.get(h, math.nan) for h in analysis.steps]}
