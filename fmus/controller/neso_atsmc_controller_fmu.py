"""NesoAtsmcController: the FMI 2.0 co-simulation adapter of the NESO-ATSMC controller.

Thin by design: the variables come from ``neso_atsmc_laws.PARAMETER_SPECS`` (parameters) and
the table below (inputs, outputs); the equations are ``neso_observer`` and ``neso_atsmc_laws``.
The shared FMI glue is shipped as ``flexcosim_controller_glue`` (fmus/common/fmu_glue.py).

Sampled-data semantics: at a communication point the outputs are a function of the current
inputs and the internal state (direct feedthrough of y, r, dr, ddr, declared so in
ModelStructure); reading them again gives the same values. doStep advances the observer, the
integrals and the adaptation across the step with the u of the current inputs held.

Reading an output never changes what doStep computes (FMI 2.0): the torque fed to the
observer is the u of the inputs set when doStep is called. Under a Gauss-Seidel exchange
(flexcosim's default) that is exactly the u the plant receives. A Jacobi master (libcosim,
ecos, ``--algorithm jacobi``) reads u before it writes the new inputs, so the plant gets the
u of the previous measurement while the observer integrates the u of the new one: the
coupling error of Jacobi with direct feedthrough, which the step-size studies measure (with a
switching law it shows as Omega_hat errors of ~10 rad/s2 at 1 ms). Wiring the plant's
tau_applied and setting use_measured_torque = 1 feeds the observer the measured torque instead.
"""

from __future__ import annotations

from typing import Any

import neso_atsmc_laws as laws
from flexcosim_controller_glue import FlexcosimSlave, Variable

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


def _parameter_variable(spec: laws.ParameterSpec) -> Variable:
    kind = "Integer" if spec.integer else "Real"
    start = int(spec.default) if spec.integer else float(spec.default)
    unit = spec.unit if kind == "Real" else "1"
    return Variable(spec.name, "parameter", unit, spec.description, start, kind=kind)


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
        *(_parameter_variable(spec) for spec in laws.PARAMETER_SPECS),
    )

    def setup_experiment(self, start_time: float, stop_time: Any = None, tolerance: Any = None) -> None:
        self.time = start_time

    def check_parameters(self, values: dict[str, Any]) -> list[str]:
        return laws.validate_parameters(values)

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
