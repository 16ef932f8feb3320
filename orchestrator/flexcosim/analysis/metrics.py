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


class _OnGrid:
    """A run's recorded columns sampled on the analysis grid. What every column shares is
    found once per run, not once per column: the recorded times as one contiguous array, and
    the zero-order hold's row per grid time (a search over all of them)."""

    def __init__(self, data: np.ndarray, dt: float) -> None:
        self.data = data
        self.time = np.ascontiguousarray(data["time"], dtype=float)
        self.grid = time_grid(float(self.time[0]), float(self.time[-1]), dt)
        self._held_rows: np.ndarray | None = None

    def linear(self, name: str) -> np.ndarray:
        """The column linearly interpolated onto the grid."""
        return np.interp(self.grid, self.time, self.data[name])

    def hold(self, name: str) -> np.ndarray:
        """Zero-order hold: the last recorded value at or before each grid time."""
        if self._held_rows is None:
            t = self.time
            index = np.searchsorted(t, self.grid + 1e-12 * max(1.0, abs(t[-1])), side="right") - 1
            self._held_rows = np.clip(index, 0, len(t) - 1)
        return self.data[name][self._held_rows]


def control_metrics(data: np.ndarray, transient: float = 5.0, band: float = 0.02,
                    dt: float = 1e-3, tau_min: float | None = None,
                    tau_max: float | None = None, prefix: tuple[str, str, str] = (
                        "plant", "controller", "reference"),
                    measured_error: bool = True) -> ControlMetrics:
    """All measures of one run recorded with the column names of our systems.

    ``measured_error``: the tracking error is the controller's recorded ``e`` (what it
    measures); False takes the plant's true ``theta - r``, as a run with a sensor between
    plant and controller must (its ``e`` is the quantised, noisy, delayed measurement's).

    ``transient``: the window excluded from RMS/max measures [s] (the paper's comparisons use
    the last 15 of 20 s). ``band``: settling band on |e| [rad]. The saturation bounds default to the extreme
    values of ``plant.tau_applied`` only if given; otherwise ``saturated_time`` counts samples
    where the applied torque differs from the command (the bound was hit).
    """
    plant, controller, reference = prefix
    sampled = _OnGrid(data, dt)
    grid = sampled.grid
    error = _tracking_error(sampled, plant, controller if measured_error else "", reference)
    abs_error = np.abs(error)
    after = _after_transient(grid, transient)
    u = sampled.hold(f"{controller}.u") if _has(data, f"{controller}.u") else np.zeros_like(grid)
    at_bound = _at_bound(sampled, u, f"{plant}.tau_applied", tau_min, tau_max)
    duration = grid[-1] - grid[0]
    tip = (np.abs(sampled.linear(f"{plant}.tip_deflection")[after]).max()
           if _has(data, f"{plant}.tip_deflection") else float("nan"))
    return ControlMetrics(
        iae=float(np.sum(abs_error) * dt),
        ise=float(np.sum(error ** 2) * dt),
        itae=float(np.sum((grid - grid[0]) * abs_error) * dt),
        rms_error=float(np.sqrt(np.mean(error[after] ** 2))),
        max_error=float(abs_error[after].max()),
        settling_time=_settling_time(grid, abs_error, band),
        max_abs_u=float(np.abs(u).max()),
        saturated_time=float(np.count_nonzero(at_bound) * dt),
        control_effort=float(np.sum(u ** 2) * dt),
        total_variation_rate=float(np.sum(np.abs(np.diff(u))) / duration) if duration > 0 else 0.0,
        rms_observer_error=_rms_observer_error(sampled, after, plant, controller),
        max_abs_tip_deflection=float(tip),
    )


def _has(data: np.ndarray, column: str) -> bool:
    return column in data.dtype.names


def _tracking_error(sampled: _OnGrid, plant: str, controller: str,
                    reference: str) -> np.ndarray:
    """The controller's recorded e (``controller`` empty: not asked), else theta - r from
    the plant and the reference."""
    if controller and _has(sampled.data, f"{controller}.e"):
        return sampled.linear(f"{controller}.e")
    return sampled.linear(f"{plant}.theta") - sampled.linear(f"{reference}.r")


def _after_transient(grid: np.ndarray, transient: float) -> np.ndarray:
    """The grid points after the transient window (all of them if the run is shorter)."""
    after = grid >= grid[0] + transient
    if not after.any():
        after = np.ones_like(grid, dtype=bool)
    return after


def _at_bound(sampled: _OnGrid, u: np.ndarray, applied_column: str,
              tau_min: float | None, tau_max: float | None) -> np.ndarray:
    """Where the applied torque is at a saturation bound (given), or differs from the command."""
    if not _has(sampled.data, applied_column):
        return np.zeros_like(sampled.grid, dtype=bool)
    applied = sampled.hold(applied_column)
    if tau_min is not None and tau_max is not None:
        return (applied <= tau_min + 1e-12) | (applied >= tau_max - 1e-12)
    return np.abs(applied - u) > 1e-12


def _settling_time(grid: np.ndarray, abs_error: np.ndarray, band: float) -> float:
    """The time after which |e| stays within ``band`` (nan: it is outside at the end)."""
    outside = np.nonzero(abs_error > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(grid) - 1:
        return float("nan")
    return float(grid[outside[-1] + 1] - grid[0])


def _rms_observer_error(sampled: _OnGrid, after: np.ndarray, plant: str,
                        controller: str) -> float:
    """RMS of Omega_hat - Omega after the transient (nan without both signals)."""
    if not (_has(sampled.data, f"{controller}.Omega_hat")
            and _has(sampled.data, f"{plant}.Omega")):
        return float("nan")
    observer_error = (sampled.linear(f"{controller}.Omega_hat")
                      - sampled.linear(f"{plant}.Omega"))
    return float(np.sqrt(np.mean(observer_error[after] ** 2)))
