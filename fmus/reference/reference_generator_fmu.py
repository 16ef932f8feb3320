"""ReferenceGenerator: the FMI 2.0 co-simulation adapter of the reference trajectories.

Outputs depend on time only: at each communication point they are r(t), r'(t), r''(t) of
``reference_trajectories``; doStep just moves the time. The shared FMI glue is shipped as
``flexcosim_reference_glue`` (see fmus/common/fmu_glue.py).
"""

from __future__ import annotations

from typing import Any

import reference_trajectories as traj
from flexcosim_reference_glue import FlexcosimSlave, Variable

_P = traj.DEFAULT_PARAMETERS


class ReferenceGenerator(FlexcosimSlave):
    """Reference r, r', r'' for the controller: sine (default r = sin t), smooth move, constant."""

    author = "flexcosim"
    description = "Reference trajectory r(t) with its first two derivatives (default: r = sin t)"
    version = "0.1.0"

    VARIABLES = (
        Variable("r", "output", "rad", "Reference hub angle"),
        Variable("dr", "output", "rad/s", "First derivative of the reference"),
        Variable("ddr", "output", "rad/s2", "Second derivative of the reference"),
        Variable("shape", "parameter", "1",
                 "1 = sine, 2 = rest-to-rest quintic move, 3 = constant", _P["shape"], kind="Integer"),
        Variable("amplitude", "parameter", "rad", "Sine amplitude, or size of the move", _P["amplitude"]),
        Variable("omega", "parameter", "rad/s", "Sine angular frequency", _P["omega"]),
        Variable("phase", "parameter", "rad", "Sine phase", _P["phase"]),
        Variable("offset", "parameter", "rad", "Constant offset (start of the move)", _P["offset"]),
        Variable("t_start", "parameter", "s", "Start time of the move (shape 2)", _P["t_start"]),
        Variable("duration", "parameter", "s", "Duration of the move (shape 2)", _P["duration"]),
    )

    def setup_experiment(self, start_time: float, stop_time: Any = None, tolerance: Any = None) -> None:
        self.time = start_time

    def check_parameters(self, values: dict[str, Any]) -> list[str]:
        return traj.validate_parameters(values)

    def start_model(self, values: dict[str, Any]) -> None:
        self.trajectory_parameters = dict(values)

    def compute_outputs(self, time: float) -> tuple:
        return traj.reference(time, self.trajectory_parameters)  # (r, dr, ddr)

    def advance(self, time: float, step: float) -> None:
        """Nothing to integrate: the outputs are functions of the time the glue keeps."""

    def model_state(self) -> dict[str, Any]:
        return {}

    def restore_model_state(self, state: dict[str, Any]) -> None:
        """No state beyond the time and the parameters, which the glue restores."""
