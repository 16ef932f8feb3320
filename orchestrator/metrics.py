"""Measures of control quality from recorded runs (defined in docs/controller.md).

Every measure is computed on a fixed analysis grid (default 1 ms), whatever the macro step
of the run, so that runs with different step sizes compare: tracking signals are linearly
interpolated onto it, the torque is held (zero-order hold: it is piecewise constant in a
sampled-data loop, and its total variation must not depend on the recording interval).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class ControlMetrics:
    """The measures of one run (units in brackets)."""

    iae: float                  # int |e| dt [rad.s]
    ise: float                  # int e^2 dt [rad2.s]
    itae: float                 # int t |e| dt [rad.s2]
    rms_error: float            # RMS of e after the transient window [rad]
    max_error: float            # max |e| after the transient window [rad]
    settling_time: float        # last time |e| leaves the band [s] (nan: never settles)
    max_abs_u: float            # max |u| of the commanded torque [N.m]
    saturated_time: float       # time with the applied torque at a bound [s]
    control_effort: float       # int u^2 dt [N2.m2.s]
    total_variation_rate: float  # sum |u_k+1 - u_k| per second: the chattering index [N.m/s]
    rms_observer_error: float   # RMS of Omega_hat - Omega after the transient [rad/s2]
    max_abs_tip_deflection: float  # max |w(L)| after the transient [m]

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


METRIC_UNITS = {
    "iae": "rad.s", "ise": "rad2.s", "itae": "rad.s2", "rms_error": "rad", "max_error": "rad",
    "settling_time": "s", "max_abs_u": "N.m", "saturated_time": "s", "control_effort": "N2.m2.s",
    "total_variation_rate": "N.m/s", "rms_observer_error": "rad/s2",
    "max_abs_tip_deflection": "m",
}


def time_grid(t0: float, t_end: float, dt: float) -> np.ndarray:
    """The grid t0 + k dt up to t_end (inclusive within rounding): the one grid builder."""
    n = math.floor((t_end - t0) / dt * (1.0 + 1e-12) + 1e-9) + 1
    return t0 + dt * np.arange(max(n, 0))


def _grid(data: np.ndarray, dt: float) -> np.ndarray:
    t = data["time"]
    return time_grid(float(t[0]), float(t[-1]), dt)


def _linear(data: np.ndarray, name: str, grid: np.ndarray) -> np.ndarray:
    return np.interp(grid, data["time"], data[name])


def _hold(data: np.ndarray, name: str, grid: np.ndarray) -> np.ndarray:
    """Zero-order hold: the last recorded value at or before each grid time."""
    t = data["time"]
    index = np.searchsorted(t, grid + 1e-12 * max(1.0, abs(t[-1])), side="right") - 1
    return data[name][np.clip(index, 0, len(t) - 1)]


def control_metrics(data: np.ndarray, transient: float = 5.0, band: float = 0.02,
                    dt: float = 1e-3, tau_min: float | None = None,
                    tau_max: float | None = None, prefix: tuple[str, str, str] = (
                        "plant", "controller", "reference")) -> ControlMetrics:
    """All measures of one run recorded with the column names of our systems.

    ``transient``: the window excluded from RMS/max measures [s] (the paper's comparisons use
    the last 15 of 20 s). ``band``: settling band on |e| [rad]. The saturation bounds default to the extreme
    values of ``plant.tau_applied`` only if given; otherwise ``saturated_time`` counts samples
    where the applied torque differs from the command (the bound was hit).
    """
    plant, controller, reference = prefix
    grid = _grid(data, dt)
    names = set(data.dtype.names)
    if f"{controller}.e" in names:
        error = _linear(data, f"{controller}.e", grid)
    else:
        error = _linear(data, f"{plant}.theta", grid) - _linear(data, f"{reference}.r", grid)
    abs_error = np.abs(error)
    after = grid >= grid[0] + transient
    if not after.any():
        after = np.ones_like(grid, dtype=bool)
    u = _hold(data, f"{controller}.u", grid) if f"{controller}.u" in names else np.zeros_like(grid)
    if f"{plant}.tau_applied" in names:
        applied = _hold(data, f"{plant}.tau_applied", grid)
        if tau_min is not None and tau_max is not None:
            at_bound = (applied <= tau_min + 1e-12) | (applied >= tau_max - 1e-12)
        else:
            at_bound = np.abs(applied - u) > 1e-12
    else:
        at_bound = np.zeros_like(grid, dtype=bool)
    outside = np.nonzero(abs_error > band)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(grid) - 1:
        settling = float("nan")
    else:
        settling = float(grid[outside[-1] + 1] - grid[0])
    if f"{controller}.Omega_hat" in names and f"{plant}.Omega" in names:
        observer_error = (_linear(data, f"{controller}.Omega_hat", grid)
                          - _linear(data, f"{plant}.Omega", grid))
        rms_observer = float(np.sqrt(np.mean(observer_error[after] ** 2)))
    else:
        rms_observer = float("nan")
    duration = grid[-1] - grid[0]
    tip = (np.abs(_linear(data, f"{plant}.tip_deflection", grid)[after]).max()
           if f"{plant}.tip_deflection" in names else float("nan"))
    return ControlMetrics(
        iae=float(np.sum(abs_error) * dt),
        ise=float(np.sum(error ** 2) * dt),
        itae=float(np.sum((grid - grid[0]) * abs_error) * dt),
        rms_error=float(np.sqrt(np.mean(error[after] ** 2))),
        max_error=float(abs_error[after].max()),
        settling_time=settling,
        max_abs_u=float(np.abs(u).max()),
        saturated_time=float(np.count_nonzero(at_bound) * dt),
        control_effort=float(np.sum(u ** 2) * dt),
        total_variation_rate=float(np.sum(np.abs(np.diff(u))) / duration) if duration > 0 else 0.0,
        rms_observer_error=rms_observer,
        max_abs_tip_deflection=float(tip),
    )
