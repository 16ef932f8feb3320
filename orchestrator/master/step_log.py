"""The step log of an adaptive run as a side file and a plot (docs/cosimulation.md).

``<output>.steps.csv`` beside the results: one row per attempted macro step (``start``,
``step``, ``error``: the scaled error estimate, 1 = at the tolerance, ``accepted``: 1 or 0),
so the result writers stay as they are. The plot shows the step size against time, rejected
attempts marked, above the controller's sliding variable ``s`` and torque ``u`` so that the
law's switching can be seen where the steps shrink.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from flexcosim.figures.plots import _pyplot, _save
from flexcosim.master.adaptive import StepLog

COLUMNS = ("start", "step", "error", "accepted")


def step_log_path(output: Path) -> Path:
    """``run.csv`` -> ``run.steps.csv`` (any extension)."""
    output = Path(output)
    return output.with_name(output.stem + ".steps.csv")


def write_step_log(log: StepLog, path: Path) -> Path:
    """Write every attempt, with full precision (repr of the floats)."""
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(COLUMNS)
        for start, step, error, accepted in zip(log.start, log.length, log.error, log.accepted):
            writer.writerow([repr(start), repr(step), repr(error), int(accepted)])
    return path


def read_step_log(path: Path) -> np.ndarray:
    """The side file as a structured array (start, step, error, accepted)."""
    return np.genfromtxt(path, delimiter=",", names=True)


def plot_step_sizes(log: StepLog, data: np.ndarray, path: Path, title: str = "") -> Path:
    """Step size over time (accepted and rejected), with s and u below it."""

    plt = _pyplot()
    start, step = np.asarray(log.start), np.asarray(log.length)
    ok = np.asarray(log.accepted, dtype=bool)
    signals = [c for c in ("controller.s", "controller.u") if c in (data.dtype.names or ())]
    fig, axes = plt.subplots(1 + len(signals), 1, figsize=(9, 2.4 * (1 + len(signals)) + 0.6),
                             sharex=True, squeeze=False)
    top = axes[0, 0]
    top.semilogy(start[ok], step[ok], ".", markersize=2, label="accepted")
    if (~ok).any():
        top.semilogy(start[~ok], step[~ok], "x", color="tab:red", markersize=3, label="rejected")
    top.set_ylabel("macro step [s]", fontsize=8)
    top.legend(fontsize=7, loc="upper right")
    top.grid(alpha=0.3, which="both")
    for axis, column in zip(axes[1:, 0], signals):
        axis.plot(data["time"], data[column], linewidth=0.8)
        axis.set_ylabel(column, fontsize=8)
        axis.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{title}: {log.n_accepted} accepted, {log.n_rejected} rejected, "
                 f"{log.do_steps} doSteps ({log.estimate})")
    return _save(fig, path)
