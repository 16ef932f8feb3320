"""NesoAtsmcController: the FMI 2.0 co-simulation adapter of the NESO-ATSMC controller.

Thin by design: the parameters are ``neso_atsmc_laws.PARAMETERS``, the inputs and outputs the
table below; the equations are ``neso_atsmc_laws`` (observer + law). Outputs depend directly on
y, r, dr, ddr; doStep advances observer and law with the u of the current inputs held. What
this means under Gauss-Seidel and Jacobi masters: docs/cosimulation.md.
"""

from __future__ import annotations

from typing import Any

import neso_atsmc_laws as laws
from flexcosim_controller_glue import FlexcosimSlave, Variable, parameter_variables

_FEEDTHROUGH = ("y", "r", "dr", "ddr")

_OUTPUTS = (
    ("u", "N.m", "Torque command"),
    ("e", "rad", "Tracking error y - r"),
    ("s", "1", "Sliding variable of the active law (0 for laws 4 and 5)"),
    ("x1_hat", "rad", "Observer estimate of the hub angle"),
    ("x2_hat", "rad/s", "Observer estimate of the hub velocity"),
    ("Omega_hat", "rad/s2", "Observer estimate of the lumped disturbance (extended state)"),
    ("theta_hat", "1", "Adaptive gain of the active law (law 3: super-twisting gain a)"),
)


class NesoAtsmcController(FlexcosimSlave):
    """NESO + adaptive integral terminal sliding mode control (and comparison laws)."""

    author = "flexcosim"
    description = (
        "Nonlinear extended state observer with the adaptive integral terminal sliding mode "
        "laws of the NESO-ATSMC paper (eq. 17 and the chattering-free eq. 28), a reconstruction "
        "of its ref. [1] (adaptive super-twisting TSMC), linear ADRC and PID"
    )
    version = "0.1.0"

    VARIABLES = (
        Variable("y", "input", "rad", "Measured hub angle"),
        Variable("r", "input", "rad", "Reference hub angle"),
        Variable("dr", "input", "rad/s", "First derivative of the reference"),
        Variable("ddr", "input", "rad/s2", "Second derivative of the reference"),
        Variable("tau_applied", "input", "N.m",
                 "Measured applied torque (used by the observer only if use_measured_torque = 1)"),
        *(Variable(name, "output", unit, text, depends_on=_FEEDTHROUGH)
          for name, unit, text in _OUTPUTS),
        *parameter_variables(laws.PARAMETERS),
    )
    PARAMETERS = laws.PARAMETERS
    PARAMETER_RULES = laws.RULES

    def start_model(self, values: dict[str, Any]) -> None:
        self.model = laws.NesoAtsmcModel(values)
        self.model.initialize(self.time, self.y)

    def compute_outputs(self, time: float) -> tuple:
        # (u, e, s, x1_hat, x2_hat, Omega_hat, theta_hat): the order of _OUTPUTS
        return self.model.output(time, self.y, self.r, self.dr, self.ddr, self.tau_applied)

    def advance(self, time: float, step: float) -> None:
        self.model.advance(time, step, self.y, self.r, self.dr, self.ddr, self.tau_applied)

    def model_state(self) -> dict[str, Any]:
        return self.model.get_state()

    def restore_model_state(self, state: dict[str, Any]) -> None:
        self.model.set_state(state)
