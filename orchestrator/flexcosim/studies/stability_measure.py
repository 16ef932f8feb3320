"""Measured stability of the co-simulated loop: does a small perturbation decay through the FMUs?

Two runs of the archive that differ only in the plant's initial hub angle (``theta0`` and
``theta0 + perturbation``) are stepped by the master; their difference in ``theta`` follows the
loop linearised along the trajectory, without the forcing of the reference and disturbance, so
its envelope decays when the loop is stable and grows when it is not. Once an unstable run has
grown into a bounded oscillation (a limit cycle), the difference is carried along it without
decaying: that is unstable too. Verdict: stable when the envelope over the last tenth of the run
is below ``DECAY`` times the envelope over the second tenth (the first holds the start), and the
run tracks (``|e| < BOUND`` over its last 80 %: a run that left, its torque pinned at the
saturation, may forget a perturbation without being stable). The
per-step growth ratio measured there is reported next to the predicted spectral radius.
docs/cosimulation.md, "Predicted stability".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.master.execution import Master
from flexcosim.system.replacement import replace_components
from flexcosim.system.ssp import read_system

#: Perturbation of the plant's theta0 [rad]: far above rounding, far below the nonlinearities.
PERTURBATION = 1e-6
#: Decay of the perturbation's envelope (last tenth over second tenth) that counts as stable.
DECAY = 0.8
#: Below this the difference is rounding noise: it has decayed completely.
NOISE = 1e-12
#: The tracking error [rad] a run must stay below to count as tracking (the study's bound).
BOUND = 1.0


def _theta(ssp: Path, plant: str, controller: str, theta0: float, algorithm: str, step: float,
           stop_time: float, replace: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(theta, e) of one run with the plant's theta0 set (``replace``: components replaced)."""

    system = read_system(ssp)
    replace_components(system, replace or {})
    system.components[plant].parameters["theta0"] = theta0
    result = Master(system, step_size=step, algorithm=algorithm,
                    record=[f"{plant}.theta", f"{controller}.e"]).run(stop_time=stop_time)
    if not result.ok:
        raise RuntimeError(str(result.error or result.interrupted))
    return (np.asarray(result.data[f"{plant}.theta"], dtype=float),
            np.asarray(result.data[f"{controller}.e"], dtype=float))


def perturbation_growth(ssp: Path, algorithm: str, step: float, stop_time: float,
                        plant: str = "plant", controller: str = "controller",
                        theta0: float | None = None, replace: dict | None = None
                        ) -> dict[str, Any]:
    """The two runs' difference: its envelope per tenth of the run, the measured growth per
    step, and the verdict (stable, or not: growing, or a run that failed)."""

    if theta0 is None:
        theta0 = float(read_system(ssp).components[plant].parameters.get("theta0", 1.0))
    try:
        base, error = _theta(ssp, plant, controller, theta0, algorithm, step, stop_time, replace)
        moved, _ = _theta(ssp, plant, controller, theta0 + PERTURBATION, algorithm, step,
                          stop_time, replace)
    except RuntimeError as error:   # an FMU refused or a value left the finite range
        return {"step": step, "algorithm": algorithm, "stable": False, "failed": str(error)}
    difference = np.abs(moved - base)
    if not np.all(np.isfinite(difference)):
        return {"step": step, "algorithm": algorithm, "stable": False, "failed": "not finite"}
    tenth = len(difference) // 10
    envelope = [float(difference[i * tenth:(i + 1) * tenth].max()) for i in range(10)]
    early, late = envelope[1], envelope[-1]
    decayed = late < NOISE or late < DECAY * early
    tracks = bool(np.all(np.abs(error[2 * tenth:]) < BOUND))
    growth = (late / early) ** (1.0 / (8 * tenth)) if early > NOISE and late > NOISE else None
    return {"step": step, "algorithm": algorithm, "stable": bool(decayed and tracks),
            "tracks": tracks, "envelope": envelope, "measured_growth_per_step": growth,
            "stop_time": stop_time}
