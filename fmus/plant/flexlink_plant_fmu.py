"""FlexibleLinkPlant: the FMI 2.0 co-simulation adapter of the flexible-link manipulator.

Thin by design: it declares the variables (names, units, descriptions: the build reads the same
table for modelDescription.xml) and calls ``flexlink_dynamics``. The shared FMI glue is shipped
inside this FMU as ``flexcosim_plant_glue`` (see fmus/common/fmu_glue.py for why).

Across a communication step [t, t + h] the inputs ``tau`` and ``tau_ext`` are held (zero-order
hold). The state is advanced by RK4 (``integrator = 1``, the default) with substeps no longer
than ``max_internal_step``, or by adaptive Dormand-Prince 5(4) (``integrator = 2``) with
``rtol`` and ``atol``.
"""

from __future__ import annotations

from typing import Any

import flexlink_dynamics as dyn
from flexcosim_plant_glue import FlexcosimSlave, Variable

_P = dyn.DEFAULT_PARAMETERS
_FEEDTHROUGH = ("tau", "tau_ext")

#: Default internal step of the RK4 integrator [s]. The 49.7 rad/s mode limits it: at 1 ms,
#: w h = 0.05 and RK4's hub-angle error under a 0.1-10 Hz chirp is 1.8e-9 rad over 10 s
#: against scipy's solve_ivp at rtol 1e-12 (tests/test_plant_fmu.py); at 2 ms (w h = 0.1)
#: it grows as h^4 to about 3e-8 rad, still 30 times inside the 1e-6 rad budget, and halves
#: the cost of long communication steps. A 1 ms communication step is one RK4 step.
DEFAULT_MAX_INTERNAL_STEP = 2e-3


class FlexibleLinkPlant(FlexcosimSlave):
    """Single flexible-link manipulator with non-symmetric actuator saturation (plant.md)."""

    author = "flexcosim"
    description = (
        "Flexible-link manipulator (assumed modes, 1-3 clamped-free modes, tip mass) with "
        "non-symmetric input saturation and the disturbance of Example 1 of the NESO-ATSMC paper"
    )
    version = "0.1.0"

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
        Variable("J_hub", "parameter", "kg.m2", "Hub inertia", _P["J_hub"]),
        Variable("L", "parameter", "m", "Link length", _P["L"]),
        Variable("rho", "parameter", "kg/m", "Link mass per unit length", _P["rho"]),
        Variable("EI", "parameter", "N.m2", "Link flexural rigidity", _P["EI"]),
        Variable("m_tip", "parameter", "kg", "Point mass (payload) at the tip", _P["m_tip"]),
        Variable("n_modes", "parameter", "1", "Number of assumed modes (1..3)", _P["n_modes"],
                 kind="Integer"),
        Variable("zeta", "parameter", "1", "Modal damping ratio", _P["zeta"]),
        Variable("b_hub", "parameter", "N.m.s/rad", "Viscous hub friction", _P["b_hub"]),
        Variable("tau_min", "parameter", "N.m", "Lower saturation bound of the actuator", _P["tau_min"]),
        Variable("tau_max", "parameter", "N.m", "Upper saturation bound of the actuator", _P["tau_max"]),
        Variable("d_cos", "parameter", "rad/s2", "Amplitude of d_cos cos(d_omega t)", _P["d_cos"]),
        Variable("d_sin", "parameter", "rad/s2", "Amplitude of d_sin sin(theta)", _P["d_sin"]),
        Variable("d_omega", "parameter", "rad/s", "Disturbance frequency", _P["d_omega"]),
        Variable("theta0", "parameter", "rad", "Initial hub angle", _P["theta0"]),
        Variable("dtheta0", "parameter", "rad/s", "Initial hub angular velocity", _P["dtheta0"]),
        Variable("integrator", "parameter", "1",
                 "Integration method across a communication step: 1 = RK4, 2 = Dormand-Prince 5(4)",
                 1, kind="Integer"),
        Variable("max_internal_step", "parameter", "s",
                 "Largest internal integration step (RK4 substep; cap of the adaptive step)",
                 DEFAULT_MAX_INTERNAL_STEP),
        Variable("rtol", "parameter", "1", "Relative tolerance of the adaptive integrator", 1e-8),
        Variable("atol", "parameter", "1", "Absolute tolerance of the adaptive integrator", 1e-10),
        # calculated parameter
        Variable("g0", "calculatedParameter", "1/(kg.m2)",
                 "Nominal input gain 1 / M_r*(0), the value the controller should use"),
    )

    def setup_experiment(self, start_time: float, stop_time: Any = None, tolerance: Any = None) -> None:
        self.time = start_time

    def check_parameters(self, values: dict[str, Any]) -> list[str]:
        problems = dyn.validate_parameters(values)
        if values["integrator"] not in (1, 2):
            problems.append(f"parameter integrator = {values['integrator']} is out of range: allowed 1 or 2")
        if not values["max_internal_step"] > 0.0:
            problems.append(
                f"parameter max_internal_step = {values['max_internal_step']} is out of range: allowed > 0"
            )
        for name in ("rtol", "atol"):
            if not values[name] > 0.0:
                problems.append(f"parameter {name} = {values[name]} is out of range: allowed > 0")
        return problems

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
        self.first_stage = None
        self.state = list(state["x"])
        self.h_adaptive = state["h_adaptive"]


if tuple(v.name for v in FlexibleLinkPlant.VARIABLES if v.causality == "output") != dyn.OUTPUT_NAMES:
    raise RuntimeError("FlexibleLinkPlant.VARIABLES must declare the outputs in the order of "
                       "flexlink_dynamics.OUTPUT_NAMES (compute_outputs returns them so)")
