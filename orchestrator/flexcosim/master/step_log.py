"""The step log of an adaptive run as a side file (docs/cosimulation.md).

``<output>.steps.csv`` beside the results: one row per attempted macro step (``start``,
``step``, ``error``: the scaled error estimate, 1 = at the tolerance, ``accepted``: 1 or 0),
so the result writers stay as they are. flexcosim.figures.plots.plot_step_sizes draws it.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from flexcosim.master.adaptive import StepLog
from flexcosim.master.output_files import step_log_path  # noqa: F401 (its home; re-exported)

COLUMNS = ("start", "step", "error", "accepted")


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
