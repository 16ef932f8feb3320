"""NesoAtsmcController: the FMI 2.0 co-simulation adapter of the NESO-ATSMC controller.

Thin by design: the parameters are ``neso_atsmc_laws.PARAMETERS``, the inputs and outputs the
table below; the equations are ``neso_atsmc_laws`` (observer + law). Outputs depend directly on
y, r, dr, ddr; doStep advances observer and law with the u of the current inputs held. What
this means under Gauss-Seidel and Jacobi masters: docs/cosimulation.md.

Start rule (host-independent): the observer and the law start from the inputs present at the
first doStep (x1_hat = y then); outputs read before it are those of that start from the
current inputs. So a host may set the inputs in initialisation mode or only before the first
doStep (docs/hosting.md).
"""

from __future__ import annotations

from typing import Any

import neso_atsmc_laws as laws
from flexcosim_controller_glue import FlexcosimSlave, Variable, parameter_variables

_FEEDTHROUGH = ("y", "r", "dr", "ddr")

_OUTPUTS = (
    ("u", "N.m", "Torque command"),
    ("e", "rad", "Tracking error y - r"),
    ("s", "rad", "Sliding variable of the active law (0 for laws 4 and 5)"),
    ("x1_hat", "rad", "Observer estimate of the hub angle"),
    ("x2_hat", "rad/s", "Observer estimate of the hub velocity"),
    ("Omega_hat", "rad/s2", "Observer estimate of the lumped disturbance (extended state)"),
    ("theta_hat", "", "Adaptive gain of the active law (law 3: super-twisting gain a) [unit: "
                      "rad/s for law 1, rad/s2 for law 2, rad^0.5/s2 for law 3]"),
)


class NesoAtsmcController(FlexcosimSlave):
    """NESO + adaptive integral terminal sliding mode control (and comparison laws)."""

    description = (
        "Nonlinear extended state observer with the adaptive integral terminal sliding mode "
        "laws of the NESO-ATSMC paper (eq. 17 and the chattering-free eq. 28), a reconstruction "
        "of its ref. [1] (adaptive super-twisting TSMC), linear ADRC and PID. The observer and "
        "the law start from the inputs present at the first doStep (outputs read before it "
        "follow the current inputs)"
    )

    VARIABLES = (
        Variable("y", "input", "rad", "Measured hub angle"),
        Variable("r", "input", "rad", "Reference hub angle"),
        Variable("dr", "input", "rad/s", "First derivative of the reference"),
        Variable("ddr", "input", "rad/s2", "Second derivative of the reference"),
        Variable("tau_applied", "input", "N.m",
                 "Measured applied torque (used by the observer only if use_measured_torque is true)"),
        *(Variable(name, "output", unit, text, depends_on=_FEEDTHROUGH)
          for name, unit, text in _OUTPUTS),
        *parameter_variables(laws.PARAMETERS),
    )
    PARAMETERS = laws.PARAMETERS
    PARAMETER_RULES = laws.RULES

    def start_model(self, values: dict[str, Any]) -> None:
        self.model = laws.NesoAtsmcModel(values)
        self.awaiting_first_step = True  # the start rule of the module docstring

    def compute_outputs(self, time: float) -> tuple:
        if self.awaiting_first_step:  # the start the current inputs would give
            self.model.initialize(self.time, self.y)
        # (u, e, s, x1_hat, x2_hat, Omega_hat, theta_hat): the order of _OUTPUTS
        return self.model.output(time, self.y, self.r, self.dr, self.ddr, self.tau_applied)

    def advance(self, time: float, step: float) -> None:
        if self.awaiting_first_step:
            self.model.initialize(self.time, self.y)
            self.awaiting_first_step = False
        self.model.advance(time, step, self.y, self.r, self.dr, self.ddr, self.tau_applied)

    def model_state(self) -> dict[str, Any]:
        return {"awaiting_first_step": self.awaiting_first_step, **self.model.get_state()}

    def restore_model_state(self, state: dict[str, Any]) -> None:
        self.model.set_state(state)
        self.awaiting_first_step = state["awaiting_first_step"]
