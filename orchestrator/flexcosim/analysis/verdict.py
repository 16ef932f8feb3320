"""Verdicts of a robustness map's runs (pure functions): bounded or diverged, settling time,
drift of the adaptive gain, from what a run stored (docs/robustness.md#verdicts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


class RoleNames(Protocol):
    """The component names of a run's plant, controller and reference (flexcosim.runs.setup.Roles)."""

    plant: str
    controller: str
    reference: str


#: Spacing of the stored signals [s] (suffix maximum of |e| and theta_hat): settling times are
#: resolved to it.
SIGNAL_DT = 0.01


# -- verdicts (pure) ---------------------------------------------------------------------------
@dataclass(frozen=True)
class VerdictOptions:
    """Thresholds of the verdict (docs/robustness.md). ``window``: the final window [s]
    (None: the last quarter of the run); ``bound``: max |e| allowed over it [rad]; ``band``:
    settling band [rad]; ``drift``: relative change of theta_hat over the window above which
    the gain is reported drifting."""

    bound: float = 1.0
    window: float | None = None
    band: float = 0.02
    drift: float = 0.05

    def window_for(self, duration: float) -> float:
        return self.window if self.window is not None else 0.25 * duration


def suffix_max(values: np.ndarray) -> np.ndarray:
    """max |v| over [i, end] for every i; a non-finite value counts as infinite."""
    magnitude = np.abs(np.asarray(values, dtype=float))
    magnitude[~np.isfinite(magnitude)] = np.inf
    return np.maximum.accumulate(magnitude[::-1])[::-1]


def settling_time(time: np.ndarray, suffix: np.ndarray, band: float) -> float:
    """The first time after which |e| stays inside the band (nan: it never does)."""
    inside = np.nonzero(suffix <= band)[0]
    if len(inside) == 0:
        return math.nan
    return float(time[inside[0]] - time[0])


def trend(time: np.ndarray, values: np.ndarray, t_from: float) -> float:
    """Least-squares slope of values over t >= t_from [unit/s] (nan with < 2 finite points)."""
    keep = (time >= t_from - 1e-12) & np.isfinite(values)
    if np.count_nonzero(keep) < 2:
        return math.nan
    return float(np.polyfit(time[keep], values[keep], 1)[0])


def verdict(record: dict[str, Any], signals: dict[str, np.ndarray] | None,
            options: VerdictOptions, window: float) -> dict[str, Any]:
    """bounded or diverged, with settling time, gain trend and the notes an engineer reads.

    Diverged: the run did not complete (FMU error, non-finite value) or max |e| over the
    final window exceeds ``bound``. A bounded run that settles only inside the window is a
    late recovery; a gain changing by more than ``drift`` (relative) over the window drifts.
    """
    worst = record.get("max_abs_e_window")
    worst = math.inf if worst is None else float(worst)
    bounded = bool(record.get("completed")) and worst <= options.bound
    out: dict[str, Any] = {"verdict": "bounded" if bounded else "diverged",
                           "settling_time": math.nan, "theta_hat_trend": math.nan,
                           "gain_drift": False, "late_recovery": False}
    if not signals or len(signals.get("time", ())) == 0:
        return out
    time = signals["time"]
    settled = settling_time(time, signals["suffix_max_e"], options.band)
    out["settling_time"] = settled
    window_start = float(time[-1]) - window
    slope = trend(time, signals["theta_hat"], window_start)
    out["theta_hat_trend"] = slope
    at_start = np.interp(window_start, time, signals["theta_hat"])
    scale = max(abs(float(at_start)), 1e-12)
    out["gain_drift"] = bool(math.isfinite(slope) and abs(slope) * window / scale > options.drift)
    out["late_recovery"] = bool(bounded and math.isfinite(settled)
                                and time[0] + settled > window_start)
    return out


# -- one run (in a worker process) -------------------------------------------------------------
def _column(data: np.ndarray, *names: str) -> np.ndarray | None:
    for name in names:
        if name in data.dtype.names:
            return np.asarray(data[name], dtype=float)
    return None


def _finite_max(values: np.ndarray | None) -> float:
    if values is None or len(values) == 0:
        return math.nan
    magnitude = np.abs(values)
    return float(np.max(magnitude)) if np.all(np.isfinite(magnitude)) else math.inf


def measures(data: np.ndarray, window_start: float, roles: RoleNames) -> tuple[dict, dict]:
    """(record measures, stored signals) of a run's rows: RMS and max |e| over the final
    window, max |tau_applied|, |u| and theta_hat over the run; |e|'s suffix maximum and
    theta_hat every SIGNAL_DT."""
    time = np.asarray(data["time"], dtype=float)
    controller = roles.controller
    error = _column(data, f"{controller}.e")
    if error is None:
        error = (np.asarray(data[f"{roles.plant}.theta"], dtype=float)
                 - np.asarray(data[f"{roles.reference}.r"], dtype=float))
    theta_hat = _column(data, f"{controller}.theta_hat")
    theta_hat = np.zeros_like(time) if theta_hat is None else theta_hat
    after = time >= window_start - 1e-12
    with np.errstate(all="ignore"):
        rms = float(np.sqrt(np.mean(error[after] ** 2))) if after.any() else math.nan
    suffix = suffix_max(error)
    record = {"rms_e": rms, "max_abs_e_window": float(suffix[after][0]) if after.any() else math.inf,
              "max_abs_tau_applied": _finite_max(_column(data, f"{roles.plant}.tau_applied")),
              "max_abs_u": _finite_max(_column(data, f"{controller}.u")),
              "max_theta_hat": float(np.max(theta_hat)) if np.all(np.isfinite(theta_hat))
              else math.inf}
    stride = max(1, round(SIGNAL_DT / max(time[1] - time[0], 1e-12))) if len(time) > 1 else 1
    rows = np.arange(0, len(time), stride)
    if rows[-1] != len(time) - 1:
        rows = np.append(rows, len(time) - 1)
    signals = {"time": time[rows], "suffix_max_e": suffix[rows], "theta_hat": theta_hat[rows]}
    return record, signals


