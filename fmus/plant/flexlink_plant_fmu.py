"""FlexibleLinkPlant: the FMI 2.0 co-simulation adapter of the flexible-link manipulator.

Thin by design: the parameters are ``flexlink_dynamics.PARAMETERS`` and
``INTEGRATOR_PARAMETERS``, the inputs and outputs the table below; the equations are
``flexlink_dynamics``. Across a communication step the inputs tau and tau_ext are held
(zero-order hold) and the state is advanced by RK4 (default) or Dormand-Prince 5(4).
"""

from __future__ import annotations

import math
from typing import Any

import flexlink_dynamics as dyn
from flexcosim_plant_glue import FlexcosimSlave, Variable, parameter_variables

_FEEDTHROUGH = ("tau", "tau_ext")


class FlexibleLinkPlant(FlexcosimSlave):
    """Single flexible-link manipulator with non-symmetric actuator saturation (docs/model.md)."""

    description = (
        "Flexible-link manipulator (assumed modes, 1-3 clamped-free modes, tip mass) with "
        "non-symmetric input saturation and the disturbance of Example 1 of the NESO-ATSMC paper"
    )

    VARIABLES = (
        # inputs
        Variable("tau", "input", "N.m", "Commanded hub torque (saturated inside the plant)"),
        Variable("tau_ext", "input", "N.m", "Extra external torque on the hub, added after saturation"),
        # outputs
        Variable("theta", "output", "rad", "Hub angle"),
        Variable("dtheta", "output", "rad/s", "Hub angular velocity"),
        Variable("ddtheta", "output", "rad/s2", "Hub angular acceleration", depends_on=_FEEDTHROUGH),
        Variable("tip_deflection", "output", "m", "Elastic deflection of the link tip w(L)"),
        Variable("tip_angle", "output", "rad", "Tip angle theta + tip_deflection / L"),
        Variable("tau_applied", "output", "N.m", "Hub torque after saturation", depends_on=("tau",)),
        Variable("tau_total", "output", "N.m",
                 "Total hub torque: saturated torque + tau_ext + disturbance torque",
                 depends_on=_FEEDTHROUGH),
        Variable("Omega", "output", "rad/s2",
                 "Lumped disturbance ddtheta - g0 tau_applied (the extended state the observer estimates)",
                 depends_on=_FEEDTHROUGH),
        Variable("energy", "output", "J", "Mechanical energy (kinetic + elastic)"),
        Variable("power_dissipated", "output", "W",
                 "Dissipated power b_hub dtheta^2 + modal damping (dE/dt = dtheta tau_total - this)"),
        # parameters
        *parameter_variables(dyn.PARAMETERS + dyn.INTEGRATOR_PARAMETERS),
        # calculated parameter
        Variable("g0", "calculatedParameter", "1/(kg.m2)",
                 "Nominal input gain 1 / M_r*(0), the value the controller should use"),
    )
    PARAMETERS = dyn.PARAMETERS + dyn.INTEGRATOR_PARAMETERS
    PARAMETER_RULES = dyn.RULES + dyn.INTEGRATOR_RULES

    def start_model(self, values: dict[str, Any]) -> None:
        self.model = dyn.FlexibleLinkModel({k: values[k] for k in dyn.DEFAULT_PARAMETERS})
        self.state = self.model.initial_state()
        self.integrator = values["integrator"]
        self.max_internal_step = values["max_internal_step"]
        self.rtol, self.atol = values["rtol"], values["atol"]
        self.h_adaptive = 0.0  # adaptive integrator's proposed step (0: not yet chosen)
        self.first_stage = None  # (time, tau, tau_ext, state, derivative) of the last outputs

    def compute_outputs(self, time: float) -> tuple:
        # dyn.OUTPUT_NAMES is the order of the outputs declared above; g0 comes last
        values, derivative = self.model.outputs_and_derivatives(time, self.state, self.tau,
                                                                self.tau_ext)
        # RK4's first stage if the next step starts here with these inputs
        self.first_stage = (time, self.tau, self.tau_ext, self.state, derivative)
        return (*values, self.model.g0)

    def advance(self, time: float, step: float) -> None:
        if abs(time - self.time) <= 1e-9 * step:
            # The same communication point: the host's t_k and our t_(k-1) + h differ by
            # rounding only. Start from our own time, whether or not outputs were read, so
            # that the first RK4 stage of the outputs just computed can be reused exactly.
            time = self.time
        if self.integrator == 1:
            stage = self.first_stage
            k1 = None
            if (stage is not None and stage[3] is self.state and stage[0] == time
                    and stage[1] == self.tau and stage[2] == self.tau_ext):
                k1 = stage[4]
            self.first_stage = None
            self.state = dyn.rk4_advance(
                self.model, time, self.state, step, self.tau, self.tau_ext, self.max_internal_step,
                k1)
        else:
            self.state, self.h_adaptive = dyn.dopri5_advance(
                self.model, time, self.state, step, self.tau, self.tau_ext,
                self.rtol, self.atol, self.h_adaptive, self.max_internal_step,
            )
        for value in self.state:
            if value - value != 0.0:  # NaN or infinity
                raise ArithmeticError(f"the plant state is not finite: {self.state}")

    def model_state(self) -> dict[str, Any]:
        return {"x": list(self.state), "h_adaptive": self.h_adaptive}

    def restore_model_state(self, state: dict[str, Any]) -> None:
        x = list(state["x"])
        if len(x) != len(self.state) or not all(isinstance(v, float) and math.isfinite(v) for v in x):
            raise ValueError(f"x must be {len(self.state)} finite numbers for these parameters")
        self.first_stage = None
        self.state = x
        self.h_adaptive = state["h_adaptive"]


if tuple(v.name for v in FlexibleLinkPlant.VARIABLES if v.causality == "output") != dyn.OUTPUT_NAMES:
    raise RuntimeError("FlexibleLinkPlant.VARIABLES must declare the outputs in the order of "
                       "flexlink_dynamics.OUTPUT_NAMES (compute_outputs returns them so)")
