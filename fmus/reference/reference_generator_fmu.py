"""ReferenceGenerator: the FMI 2.0 co-simulation adapter of the reference trajectories.

Outputs depend on time only: at each communication point they are r(t), r'(t), r''(t) of
``reference_trajectories`` (parameters: ``reference_trajectories.PARAMETERS``); doStep just
moves the time.
"""

from __future__ import annotations

from typing import Any

import reference_trajectories as traj
from flexcosim_reference_glue import FlexcosimSlave, Variable, parameter_variables


class ReferenceGenerator(FlexcosimSlave):
    """Reference r, r', r'' for the controller: sine (default r = sin t), smooth move, constant."""

    description = "Reference trajectory r(t) with its first two derivatives (default: r = sin t)"

    VARIABLES = (
        Variable("r", "output", "rad", "Reference hub angle"),
        Variable("dr", "output", "rad/s", "First derivative of the reference"),
        Variable("ddr", "output", "rad/s2", "Second derivative of the reference"),
        *parameter_variables(traj.PARAMETERS),
    )
    PARAMETERS = traj.PARAMETERS
    PARAMETER_RULES = traj.RULES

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
