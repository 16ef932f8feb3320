"""The records of finished runs, as the store keeps them and the batches pass them on.

A module of its own, below both the run (flexcosim.runs.run) and the store
(flexcosim.runs.store), so that neither imports the other for these types
(docs/cosimulation.md#runs-of-studies-and-sweeps says what each field means).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, TypedDict

if TYPE_CHECKING:
    import numpy as np


class RunRecord(TypedDict, total=False):
    """A finished run as the store keeps it (one JSON line of ``runs.jsonl``; its signals are in
    ``runs/<key>.npz``). docs/cosimulation.md#runs-of-studies-and-sweeps says what each means."""

    key: str
    status: str                    # "ok" or "failed"
    failure: str | None            # None, "setup", "fmu", "unbounded" or "worker"
    message: str                   # one line: why it failed
    completed: bool                # reached the stop time
    t_end: float
    bounded: bool
    max_tracking_error: float
    wall_time: float
    n_steps: int
    controller_step: float | None  # the controller's period where it is multi-rate
    metrics: dict[str, float]      # flexcosim.analysis.metrics.ControlMetrics
    measures: dict[str, float]     # run_measures
    log: list[str]                 # the FMUs' last log lines
    spec: dict[str, Any]           # RunSpec.identity()
    has_signals: bool
    # a robustness map's run (flexcosim.analysis.verdict.measures)
    rms_e: float
    max_abs_e_window: float
    max_abs_tau_applied: float
    max_abs_u: float
    max_theta_hat: float


class RunOutcome(TypedDict):
    """What a run's task returns to the batch: its record and its stored signals."""

    record: RunRecord
    signals: dict[str, np.ndarray]
