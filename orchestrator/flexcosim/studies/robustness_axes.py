"""Axes of a robustness map and the bisection of their boundaries (pure functions).

An axis is a parameter, a factor over several parameters or the macro step, with a grid of
values; a :class:`Bracket` holds a boundary between a bounded and a diverged value and is
narrowed by bisection to a resolution stated as a fraction of the axis span
(docs/robustness.md#maps). An axis over an Integer parameter (``integer``) runs integers only:
its grid is rounded to distinct integers, its bisection points are integers, and a bracket
between two adjacent integers is resolved (docs/robustness.md#integer-axes).
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from flexcosim.runs.setup import SetupError
from flexcosim.system.settings import number_text

#: Grid points of an axis when ``:N`` is not given.
DEFAULT_POINTS = 7

#: An axis is geometric (points and bisection evenly spaced in log) when 0 < LOW and
#: HIGH >= GEOMETRIC_RATIO * LOW.
GEOMETRIC_RATIO = 10.0


# -- axes ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """One axis: ``kind`` "parameter" (sets one value), "scale" (multiplies the nominal values
    of ``references``) or "step" (the macro step); ``values`` an explicit grid (steps)."""

    name: str
    kind: str
    references: tuple[str, ...]
    low: float
    high: float
    points: int = DEFAULT_POINTS
    values: tuple[float, ...] | None = None
    integer: bool = False

    @property
    def geometric(self) -> bool:
        return self.low > 0.0 and self.high >= GEOMETRIC_RATIO * self.low

    def grid(self) -> list[float]:
        """The grid values, low to high."""
        if self.values is not None:
            return sorted(set(self.values))
        if self.points < 2 or self.high == self.low:
            return [self.low]
        if self.integer:
            return integer_grid(self)
        if self.geometric:
            return [float(v) for v in np.geomspace(self.low, self.high, self.points)]
        return [float(v) for v in np.linspace(self.low, self.high, self.points)]

    def position(self, value: float) -> float:
        """Where a value lies along the axis, 0 at LOW and 1 at HIGH (in log if geometric)."""
        if self.high == self.low:
            return 0.0
        if self.geometric:
            return math.log(value / self.low) / math.log(self.high / self.low)
        return (value - self.low) / (self.high - self.low)

    def midpoint(self, a: float, b: float) -> float:
        """The bisection point of [a, b] (geometric mean on a geometric axis); on an integer
        axis the integer nearest to it strictly inside, or ``a`` when a and b are adjacent."""
        if self.geometric and a > 0.0 and b > 0.0:
            middle = math.sqrt(a * b)
        else:
            middle = 0.5 * (a + b)
        if not self.integer:
            return middle
        low, high = min(a, b), max(a, b)
        if high - low <= 1.0:
            return a
        return float(min(max(round(middle), low + 1.0), high - 1.0))


def integer_grid(axis: Axis) -> list[float]:
    """The grid of an integer axis: every integer of [LOW, HIGH] when there are at most N,
    else the N points (in log on a geometric axis) rounded to distinct integers."""
    low, high = math.ceil(axis.low), math.floor(axis.high)
    if high - low + 1 <= axis.points:
        return [float(v) for v in range(low, high + 1)]
    spaced = (np.geomspace(low, high, axis.points) if axis.geometric
              else np.linspace(low, high, axis.points))
    return sorted({float(round(v)) for v in spaced})


def integer_axis(axis: Axis, reference: str, option: str) -> Axis:
    """The axis as an integer axis (its parameter ``reference`` is an FMU Integer); refuse in
    one line a non-integer LOW or HIGH, and a scale (a factor times integers makes
    non-integers)."""
    if axis.kind != "parameter":
        raise SetupError(f"{option}: {reference} is Integer in the FMU, and a scale multiplies "
                         "it into non-integers; give it an --axis of its own")
    if not (float(axis.low).is_integer() and float(axis.high).is_integer()):
        raise SetupError(f"{option}: {reference} is Integer in the FMU, so LOW and HIGH must "
                         f"be integers (got {axis.low:g}:{axis.high:g})")
    return replace(axis, integer=True)


def _range(text: str, option: str) -> tuple[float, float, int]:
    """``LOW:HIGH[:N]`` -> (low, high, points); real numbers always (0:1 is a range)."""
    parts = [p.strip() for p in text.split(":")]
    if len(parts) not in (2, 3):
        raise SetupError(f"{option}: expected LOW:HIGH or LOW:HIGH:N, got '{text}'")
    try:
        low, high = number_text(parts[0]), number_text(parts[1])
        points = int(number_text(parts[2])) if len(parts) == 3 else DEFAULT_POINTS
        if len(parts) == 3 and not parts[2].isdigit():
            raise ValueError(parts[2])
    except ValueError:
        raise SetupError(f"{option}: LOW and HIGH must be numbers and N an integer") from None
    if not (math.isfinite(low) and math.isfinite(high)) or high <= low:
        raise SetupError(f"{option}: need finite numbers LOW < HIGH")
    if points < 2:
        raise SetupError(f"{option}: N = {points} grid points, need N >= 2 (LOW and HIGH at "
                         "least)")
    return low, high, points


def _reference(text: str, option: str) -> str:
    component, dot, variable = text.strip().partition(".")
    if not dot or not component or not variable:
        raise SetupError(f"{option}: '{text}' is not of the form component.variable")
    return text.strip()


def parse_axis(text: str) -> Axis:
    """``component.variable=LOW:HIGH[:N]``: one parameter varied alone."""
    name, sep, spec = text.partition("=")
    option = f"--axis {text}"
    if not sep:
        raise SetupError(f"{option}: expected component.variable=LOW:HIGH[:N]")
    reference = _reference(name, option)
    low, high, points = _range(spec, option)
    return Axis(reference, "parameter", (reference,), low, high, points)


def parse_scale(text: str) -> Axis:
    """``NAME=C.V1,C.V2:LOW:HIGH[:N]``: one factor multiplying several nominal values."""
    name, sep, spec = text.partition("=")
    option = f"--scale {text}"
    references, colon, span = spec.partition(":")
    if not sep or not name.strip() or not colon:
        raise SetupError(f"{option}: expected NAME=C.V1,C.V2:LOW:HIGH[:N]")
    refs = tuple(_reference(r, option) for r in references.split(",") if r.strip())
    if not refs:
        raise SetupError(f"{option}: no parameters to scale")
    low, high, points = _range(span, option)
    return Axis(name.strip(), "scale", refs, low, high, points)


def step_axis(steps: list[float]) -> Axis:
    """The macro step as an axis; the given steps are its grid."""
    if not steps or any(not (h > 0.0 and math.isfinite(h)) for h in steps):
        raise SetupError("--steps: give positive step sizes [s]")
    return Axis("step", "step", (), min(steps), max(steps), len(set(steps)), tuple(steps))


# -- bisection (pure) --------------------------------------------------------------------------
@dataclass(frozen=True)
class Bracket:
    """A boundary known to lie between a bounded and a diverged value of one axis."""

    bounded: float
    diverged: float

    def width(self, axis: Axis) -> float:
        """The bracket's width as a fraction of the axis span (of its log span on a log axis;
        of its linear span when an end is <= 0, the nominal value beyond LOW, where the log
        has no value)."""
        if axis.geometric and min(self.bounded, self.diverged) <= 0.0:
            return abs(self.bounded - self.diverged) / (axis.high - axis.low)
        return abs(axis.position(self.bounded) - axis.position(self.diverged))


def resolved(bracket: Bracket, axis: Axis, resolution: float) -> bool:
    """The bracket is narrower than ``resolution`` (a fraction of the axis span), or so narrow
    that its midpoint is one of its ends (floats cannot split it: bisecting on would run the
    same point for ever); on an integer axis, also when its ends are adjacent integers."""
    if axis.integer and abs(bracket.bounded - bracket.diverged) <= 1.0:
        return True
    if bracket.width(axis) <= resolution:
        return True
    middle = axis.midpoint(bracket.bounded, bracket.diverged)
    return middle in (bracket.bounded, bracket.diverged)


#: The finest resolution allowed, in units of the smallest step floats can make along an axis
#: (relative to its span): far enough from rounding that every bisection moves the midpoint.
RESOLUTION_MARGIN = 1e4


def finest_resolution(axis: Axis) -> float:
    """The smallest ``--resolution`` the axis can be bisected to: RESOLUTION_MARGIN times the
    spacing of doubles near its largest end, as a fraction of its (log) span."""
    if axis.geometric:
        return RESOLUTION_MARGIN * sys.float_info.epsilon / math.log(axis.high / axis.low)
    largest = max(abs(axis.low), abs(axis.high))
    return RESOLUTION_MARGIN * math.ulp(largest) / (axis.high - axis.low)


def check_resolution(axes: list[Axis], resolution: float) -> None:
    """Refuse a ``--resolution`` outside (0, 1) or finer than floats separate on an axis."""
    if not 0.0 < resolution < 1.0:  # NaN included
        raise SetupError(f"--resolution {resolution:g}: must be in (0, 1), a fraction of the "
                         "axis span")
    for axis in axes:
        finest = finest_resolution(axis)
        if resolution < finest:
            raise SetupError(f"--resolution {resolution:g}: finer than floats can bisect the "
                             f"axis {axis.name} [{axis.low:g}, {axis.high:g}]; give at least "
                             f"{finest:.2g}")


def narrow(bracket: Bracket, value: float, bounded: bool) -> Bracket:
    """The half of the bracket that still holds the boundary after a run at ``value``."""
    return replace(bracket, bounded=value) if bounded else replace(bracket, diverged=value)


def brackets_around(values: list[float], bounded: list[bool], nominal: float) -> dict[str, Any]:
    """The bounded interval of a grid that contains the nominal point.

    Returns ``lower``/``upper``: a Bracket, or None when the grid is bounded up to its end;
    ``low_end``/``high_end``: the extreme bounded values of that interval; ``islands``: bounded
    points beyond a diverged one; ``nominal_bounded``.
    """
    pairs = sorted(zip(values, bounded))
    index = min(range(len(pairs)), key=lambda i: abs(pairs[i][0] - nominal))
    out: dict[str, Any] = {"lower": None, "upper": None, "low_end": None, "high_end": None,
                           "islands": 0, "nominal_bounded": pairs[index][1]}
    if not pairs[index][1]:
        out["islands"] = sum(ok for _, ok in pairs)
        return out
    low = index
    while low > 0 and pairs[low - 1][1]:
        low -= 1
    high = index
    while high < len(pairs) - 1 and pairs[high + 1][1]:
        high += 1
    out["low_end"], out["high_end"] = pairs[low][0], pairs[high][0]
    if low > 0:
        out["lower"] = Bracket(pairs[low][0], pairs[low - 1][0])
    if high < len(pairs) - 1:
        out["upper"] = Bracket(pairs[high][0], pairs[high + 1][0])
    out["islands"] = sum(ok for i, (_, ok) in enumerate(pairs) if i < low or i > high)
    return out




def verdict_changes(values: list[float], bounded: list[bool]) -> list[Bracket]:
    """A bracket between every two neighbouring values whose verdicts differ: each is
    bisected, so no band between two grid points of different verdicts is missed."""
    pairs = sorted(zip(values, bounded))
    return [Bracket(a if ok_a else b, b if ok_a else a)
            for (a, ok_a), (b, ok_b) in itertools.pairwise(pairs) if ok_a != ok_b]


def bands(axis: Axis, values: list[float], bounded: list[bool]) -> list[dict[str, Any]]:
    """Every bounded band of the tested values (grid and bisection points), low to high.

    A band is a maximal run of bounded neighbours; each end is the middle of the bracket to
    the diverged neighbour (``*_diverged`` its value), or the last tested value when the band
    reaches the end of the tested range (``*_diverged`` None)."""
    pairs = sorted(zip(values, bounded))
    found: list[dict[str, Any]] = []
    start = None
    for i, (_, ok) in enumerate(pairs):
        if ok and start is None:
            start = i
        if ok and (i == len(pairs) - 1 or not pairs[i + 1][1]):
            found.append(_band(axis, pairs, start, i))
            start = None
    return found


def _band(axis: Axis, pairs: list[tuple[float, bool]], first: int, last: int) -> dict[str, Any]:
    band: dict[str, Any] = {}
    for side, index, neighbour in (("lower", first, first - 1), ("upper", last, last + 1)):
        inside = pairs[index][0]
        outside = pairs[neighbour][0] if 0 <= neighbour < len(pairs) else None
        band[f"{side}_bounded"], band[f"{side}_diverged"] = inside, outside
        # an integer axis has no value between two integers: its band ends at one it ran
        band[side] = inside if outside is None or axis.integer else axis.midpoint(inside, outside)
    return band


def band_text(band: dict[str, Any], digits: int = 3) -> str:
    """[lower, upper], "(end)" after an end bounded up to the end of the tested range."""
    ends = [f"{band[side]:.{digits}g}" + (" (end)" if band[f"{side}_diverged"] is None else "")
            for side in ("lower", "upper")]
    return f"[{ends[0]}, {ends[1]}]"


def halton(count: int, dimensions: int) -> list[list[float]]:
    """The first ``count`` points of the Halton sequence in [0, 1)^dimensions (bases 2, 3, 5,
    ...): a deterministic space-filling sample (J. H. Halton, Numer. Math. 2, 1960)."""
    primes: list[int] = []
    candidate = 2
    while len(primes) < dimensions:
        if all(candidate % p for p in primes):
            primes.append(candidate)
        candidate += 1
    points = []
    for index in range(1, count + 1):
        point = []
        for base in primes:
            f, value, i = 1.0, 0.0, index
            while i > 0:
                f /= base
                value += f * (i % base)
                i //= base
            point.append(value)
        points.append(point)
    return points


def at_position(axis: Axis, position: float) -> float:
    """The value at a position in [0, 1] along the axis (in log when log-spaced; the nearest
    integer on an integer axis)."""
    if axis.geometric:
        value = float(axis.low * (axis.high / axis.low) ** position)
    else:
        value = float(axis.low + position * (axis.high - axis.low))
    return float(round(value)) if axis.integer else value
