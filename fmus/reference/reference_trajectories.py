"""Reference trajectories r(t), r'(t), r''(t) for the controller (pure, standard library only).

Shipped inside ReferenceGenerator.fmu as a top-level module (hence the project-unique name).

Shapes (parameter ``shape``):

1. sine: ``r = offset + amplitude sin(omega t + phase)``, the paper's ``r = sin t`` by default;
2. rest-to-rest move: a quintic polynomial from ``offset`` to ``offset + amplitude``, starting
   at ``t_start`` and lasting ``duration``; position, velocity and acceleration are continuous
   (zero velocity and acceleration at both ends), the usual point-to-point motion for a
   flexible arm, which a step would excite violently;
3. constant: ``r = offset`` (regulation).
"""

from __future__ import annotations

import math

SHAPES = {1: "sine", 2: "rest-to-rest quintic move", 3: "constant"}

DEFAULT_PARAMETERS: dict[str, float] = {
    "shape": 1,
    "amplitude": 1.0,
    "omega": 1.0,
    "phase": 0.0,
    "offset": 0.0,
    "t_start": 0.0,
    "duration": 2.0,
}


def validate_parameters(values: dict[str, float]) -> list[str]:
    """One message per invalid parameter, naming it, its value and the allowed range."""
    problems = []
    for name, value in values.items():
        if isinstance(value, float) and not math.isfinite(value):
            problems.append(f"parameter {name} = {value} is not finite")
    if values["shape"] not in SHAPES:
        problems.append(f"parameter shape = {values['shape']} is out of range: allowed 1 (sine), "
                        "2 (rest-to-rest move) or 3 (constant)")
    if not values["duration"] > 0.0:
        problems.append(f"parameter duration = {values['duration']} is out of range: allowed > 0")
    return problems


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
        # s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5
        s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        ds = 30.0 * tau * tau * (1.0 - tau) ** 2
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
        return (offset + amplitude * s, amplitude * ds / duration,
                amplitude * dds / (duration * duration))
    return offset, 0.0, 0.0
