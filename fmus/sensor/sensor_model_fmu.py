"""SensorModel: the FMI 2.0 co-simulation adapter of the sensor and timing model.

Between plant and controller: theta -> y_measured (encoder, bias, noise, delay) and
u -> tau_commanded (the actuator's torque lag), by ``sensor_model`` (parameters:
``sensor_model.PARAMETERS``). One sample per communication point: the noise of a sample is
drawn once, and the generator moves on at each doStep, so that outputs read twice at one
point agree and a state restored continues the same noise (docs/fmus.md, "SensorModel").
"""

from __future__ import annotations

import math
from typing import Any

import sensor_model as sensing
from flexcosim_sensor_glue import FlexcosimSlave, Variable, parameter_variables


class SensorModel(FlexcosimSlave):
    """Encoder quantisation, bias, seeded white noise and delay of the hub angle; a
    first-order lag of the torque. Transparent by default."""

    description = ("Sensor and timing between plant and controller: encoder, bias, seeded noise, "
                   "delay of the hub angle; first-order torque lag (default: transparent)")

    VARIABLES = (
        Variable("theta", "input", "rad", "Hub angle of the plant, as the encoder sees it"),
        Variable("u", "input", "N.m", "Torque the controller commands"),
        Variable("y_measured", "output", "rad",
                 "Measured hub angle: theta quantised, biased, with noise, delayed",
                 depends_on=("theta",)),
        Variable("tau_commanded", "output", "N.m",
                 "Torque the actuator delivers to the plant: u through the first-order lag",
                 depends_on=("u",)),
        *parameter_variables(sensing.PARAMETERS),
    )
    PARAMETERS = sensing.PARAMETERS
    PARAMETER_RULES = sensing.RULES

    def start_model(self, values: dict[str, Any]) -> None:
        self.sensor_parameters = dict(values)
        self.generator = sensing.initial_generator(values["seed"])
        self.delay_line = sensing.DelayLine(int(values["delay_samples"]))
        self.tau_out = 0.0

    def sample(self) -> float:
        """The measured sample of this communication point (its noise drawn, not consumed)."""
        noise = 0.0
        if self.sensor_parameters["noise_std"] != 0.0:
            noise = sensing.normal_draw(self.generator)[1]
        return sensing.measured(self.theta, noise, self.sensor_parameters)

    def compute_outputs(self, time: float) -> tuple:
        y_measured = self.delay_line.output(self.sample())
        lag = self.sensor_parameters["torque_time_constant"]
        return y_measured, (self.u if lag == 0.0 else self.tau_out)

    def advance(self, time: float, step: float) -> None:
        self.delay_line.push(self.sample())
        self.generator = sensing.normal_draw(self.generator)[0]
        lag = self.sensor_parameters["torque_time_constant"]
        if lag != 0.0:
            self.tau_out = sensing.lagged_torque(self.tau_out, self.u, step, lag)

    def model_state(self) -> dict[str, Any]:
        line = self.delay_line
        return {"generator": self.generator, "tau_out": self.tau_out, "ring": list(line.ring),
                "next": line.next, "filled": line.filled}

    def restore_model_state(self, state: dict[str, Any]) -> None:
        line = sensing.DelayLine(self.delay_line.delay)
        ring, generator = list(state["ring"]), state["generator"]
        if len(ring) != line.delay or not all(isinstance(v, float) and math.isfinite(v) for v in ring):
            raise ValueError(f"ring must be {line.delay} finite numbers for these parameters")
        if not (isinstance(generator, int) and 0 <= generator <= sensing.MASK64):
            raise ValueError("generator must be an integer in [0, 2^64)")
        if not (0 <= state["next"] < max(line.delay, 1) and 0 <= state["filled"] <= line.delay):
            raise ValueError("next and filled do not fit the delay")
        line.ring, line.next, line.filled = ring, int(state["next"]), int(state["filled"])
        self.delay_line, self.generator, self.tau_out = line, generator, float(state["tau_out"])
