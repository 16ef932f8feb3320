"""Reference trajectories r(t), r'(t), r''(t) for the controller (pure, standard library only).

Shipped inside ReferenceGenerator.fmu. Shapes (parameter ``shape``): a sine (the paper's
r = sin t by default), a rest-to-rest quintic move (continuous position, velocity and
acceleration, the usual point-to-point motion for a flexible arm), a constant, and a
pick-and-place cycle (quintic moves back and forth between two positions, each followed by a
dwell: a robot's work, where a co-simulation's best step varies). ``PARAMETERS`` declares the
parameters once. Formulas: docs/model.md, "Reference trajectories".
"""

from __future__ import annotations

import math

import flexcosim_parameters as declared
from flexcosim_parameters import CrossRule, Parameter, enumeration

#: The shapes: (name, description), the items of the ``shape`` enumeration (1, 2, 3).
SHAPES = (("sine", "sine"), ("move", "rest-to-rest quintic move"), ("constant", "constant"),
          ("pick_and_place", "quintic moves back and forth with dwells"))


def _bounded(name: str, default: float, unit: str, description: str, low: float,
             high: float) -> Parameter:
    """A Real parameter in [low, high]: beyond, r'' can overflow (docs/model.md, "Reference")."""
    return Parameter(name, default, unit, description, minimum=low, maximum=high)


PARAMETERS: tuple[Parameter, ...] = (
    enumeration("shape", 1, "Reference shape", SHAPES),
    Parameter("amplitude", 1.0, "rad", "Sine amplitude, or size of the move"),
    _bounded("omega", 1.0, "rad/s", "Sine angular frequency", -1e3, 1e3),
    Parameter("phase", 0.0, "rad", "Sine phase"),
    Parameter("offset", 0.0, "rad", "Constant offset (start of the move)"),
    Parameter("t_start", 0.0, "s", "Start time of the move (shapes 2 and 4)"),
    _bounded("duration", 2.0, "s", "Duration of the move (shapes 2 and 4)", 1e-3, 1e6),
    _bounded("dwell", 1.5, "s", "Rest after each move (shape 4)", 0.0, 1e6),
)

#: r'' of the sine is -amplitude omega^2 sin(.): |amplitude| max(1, omega^2) is bounded by
#: this, so that r, r' and r'' stay finite.
SINE_LIMIT = 1e300

RULES: tuple[CrossRule, ...] = (
    CrossRule(("amplitude", "shape", "omega"),
              "shape != 1 or abs(amplitude) * max(1.0, omega * omega) <= SINE_LIMIT",
              f"a sine (shape 1) needs |amplitude| max(1, omega^2) <= {SINE_LIMIT:.0e} (r'' finite)"
              .replace("e+", "e"), {"SINE_LIMIT": SINE_LIMIT}),
)

DEFAULT_PARAMETERS: dict[str, float] = declared.defaults(PARAMETERS)


def validate_parameters(values: dict[str, float]) -> list[str]:
    """One message per invalid parameter, naming it, its value and what is allowed."""
    return declared.validate(PARAMETERS, values, RULES, "ReferenceGenerator")


def _quintic(offset: float, amplitude: float, duration: float,
             tau: float) -> tuple[float, float, float]:
    """(r, r', r'') of the rest-to-rest move from offset by amplitude, at tau in (0, 1):
    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5."""
    s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau * tau * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return (offset + amplitude * s, amplitude * ds / duration,
            amplitude * dds / (duration * duration))


def pick_and_place(t: float, p: dict[str, float]) -> tuple[float, float, float]:
    """(r, r', r'') of shape 4: at rest at ``offset`` until ``t_start``, then cycles of a move
    of ``duration`` and a rest of ``dwell``, the moves alternately to ``offset + amplitude``
    (even cycles) and back to ``offset`` (odd ones), each the quintic of shape 2."""
    offset, amplitude, duration = p["offset"], p["amplitude"], p["duration"]
    elapsed = t - p["t_start"]
    if elapsed <= 0.0:
        return offset, 0.0, 0.0
    cycle = duration + p["dwell"]
    k = math.floor(elapsed / cycle)
    into = elapsed - k * cycle
    start, size = (offset, amplitude) if k % 2 == 0 else (offset + amplitude, -amplitude)
    tau = into / duration
    if tau >= 1.0:
        return start + size, 0.0, 0.0
    return _quintic(start, size, duration, tau)


def reference(t: float, p: dict[str, float]) -> tuple[float, float, float]:
    """(r, r', r'') at time t for the parameters p."""
    shape = p["shape"]
    offset, amplitude = p["offset"], p["amplitude"]
    if shape == 1:
        omega = p["omega"]
        angle = omega * t + p["phase"]
        s, c = math.sin(angle), math.cos(angle)
        return (offset + amplitude * s, amplitude * omega * c, -amplitude * omega * omega * s)
    if shape == 2:
        duration = p["duration"]
        tau = (t - p["t_start"]) / duration
        if tau <= 0.0:
            return offset, 0.0, 0.0
        if tau >= 1.0:
            return offset + amplitude, 0.0, 0.0
        return _quintic(offset, amplitude, duration, tau)
    if shape == 4:
        return pick_and_place(t, p)
    return offset, 0.0, 0.0
